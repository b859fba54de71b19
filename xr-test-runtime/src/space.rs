//! Reference spaces (VIEW, LOCAL, STAGE), action spaces and `xrLocateSpace`.
//!
//! Everything is located in LOCAL space first: LOCAL's origin is the head's start, STAGE's
//! origin is 1.6 m below it (on the floor), VIEW follows the trace's head pose, and an
//! action space follows its hand's grip or aim pose while its pose action is active.

use glam::Vec3;
use openxr_sys as xr;
use openxr_sys::Handle;

use crate::ffi::{check_type, find_in_out_chain, guard, in_ref, out_mut, two_call, XrRes};
use crate::math::Rigid;
use crate::session::REFERENCE_SPACES;
use crate::state::{self, Kind, Runtime, Space, SpaceKind};

/// How far STAGE's origin (the floor) is below LOCAL's (the head's start).
pub const STAGE_HEIGHT_M: f32 = 1.6;

/// The STAGE bounds `xrGetReferenceSpaceBoundsRect` reports (metres, x by z).
pub const STAGE_BOUNDS_M: [f32; 2] = [3.0, 3.0];

pub(crate) extern "system" fn enumerate_reference_spaces(
    session: xr::Session,
    cap: u32,
    count: *mut u32,
    out: *mut xr::ReferenceSpaceType,
) -> xr::Result {
    guard(|| {
        state::lock().session(session)?;
        // SAFETY: the app's count and array pointers.
        unsafe { two_call(cap, count, out, &REFERENCE_SPACES) }
    })
}

pub(crate) extern "system" fn create_reference_space(
    session: xr::Session,
    info: *const xr::ReferenceSpaceCreateInfo,
    out: *mut xr::Space,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        rt.session(session)?;
        // SAFETY: the app's create info and output pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::REFERENCE_SPACE_CREATE_INFO)?;
        if !REFERENCE_SPACES.contains(&info.reference_space_type) {
            return Err(xr::Result::ERROR_REFERENCE_SPACE_UNSUPPORTED);
        }
        let offset =
            Rigid::from_xr(&info.pose_in_reference_space).ok_or(xr::Result::ERROR_POSE_INVALID)?;
        let h = rt.new_handle(Kind::Space);
        rt.spaces.insert(
            h,
            Space {
                session: session.into_raw(),
                kind: SpaceKind::Reference(info.reference_space_type),
                offset,
            },
        );
        *out = xr::Space::from_raw(h);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn get_reference_space_bounds_rect(
    session: xr::Session,
    ty: xr::ReferenceSpaceType,
    bounds: *mut xr::Extent2Df,
) -> xr::Result {
    guard(|| {
        state::lock().session(session)?;
        // SAFETY: the app's output struct.
        let b = unsafe { out_mut(bounds)? };
        match ty {
            xr::ReferenceSpaceType::STAGE => {
                *b = xr::Extent2Df {
                    width: STAGE_BOUNDS_M[0],
                    height: STAGE_BOUNDS_M[1],
                };
                Ok(xr::Result::SUCCESS)
            }
            xr::ReferenceSpaceType::VIEW | xr::ReferenceSpaceType::LOCAL => {
                *b = xr::Extent2Df {
                    width: 0.0,
                    height: 0.0,
                };
                Ok(xr::Result::SPACE_BOUNDS_UNAVAILABLE)
            }
            _ => Err(xr::Result::ERROR_REFERENCE_SPACE_UNSUPPORTED),
        }
    })
}

pub(crate) extern "system" fn create_action_space(
    session: xr::Session,
    info: *const xr::ActionSpaceCreateInfo,
    out: *mut xr::Space,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let instance = rt.session(session)?.instance;
        // SAFETY: the app's create info and output pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::ACTION_SPACE_CREATE_INFO)?;
        let action = info.action.into_raw();
        let a = rt
            .actions
            .get(&action)
            .filter(|a| a.instance == instance)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        if a.ty != xr::ActionType::POSE_INPUT {
            return Err(xr::Result::ERROR_ACTION_TYPE_MISMATCH);
        }
        let sub = info.subaction_path.into_raw();
        crate::input::check_subaction(&rt, instance, &a.subactions, sub)?;
        let offset =
            Rigid::from_xr(&info.pose_in_action_space).ok_or(xr::Result::ERROR_POSE_INVALID)?;
        let h = rt.new_handle(Kind::Space);
        rt.spaces.insert(
            h,
            Space {
                session: session.into_raw(),
                kind: SpaceKind::Action {
                    action,
                    subaction: sub,
                },
                offset,
            },
        );
        *out = xr::Space::from_raw(h);
        Ok(xr::Result::SUCCESS)
    })
}

/// Where a space is in LOCAL space now (`None`: not tracked, e.g. an inactive action).
pub(crate) fn locate_in_local(rt: &Runtime, space: u64) -> XrRes<Option<Rigid>> {
    let sp = rt
        .spaces
        .get(&space)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    let s = rt
        .sessions
        .get(&sp.session)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    let i = rt
        .instances
        .get(&s.instance)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    let frame = i.trace.frame(s.frames_ended);
    let origin = match sp.kind {
        SpaceKind::Reference(xr::ReferenceSpaceType::VIEW) => Rigid::from_trace(&frame.head),
        SpaceKind::Reference(xr::ReferenceSpaceType::STAGE) => {
            Rigid::translation(Vec3::new(0.0, -STAGE_HEIGHT_M, 0.0))
        }
        SpaceKind::Reference(_) => Rigid::IDENTITY,
        SpaceKind::Action { action, subaction } => {
            let st = s.action_states.get(&(action, subaction));
            let Some((hand, aim)) = st.filter(|st| st.active).and_then(|st| st.pose) else {
                return Ok(None);
            };
            let h = if hand == 0 { &frame.left } else { &frame.right };
            if !h.active {
                return Ok(None);
            }
            Rigid::from_trace(if aim { &h.aim } else { &h.grip })
        }
    };
    Ok(Some(origin.mul(sp.offset)))
}

pub(crate) extern "system" fn locate_space(
    space: xr::Space,
    base: xr::Space,
    time: xr::Time,
    location: *mut xr::SpaceLocation,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        let (a, b) = (space.into_raw(), base.into_raw());
        let sa = rt.spaces.get(&a).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let sb = rt.spaces.get(&b).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        if sa.session != sb.session {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        // SAFETY: the app's output struct.
        let loc = unsafe { out_mut(location)? };
        check_type(loc.ty, xr::StructureType::SPACE_LOCATION)?;
        if time.as_nanos() <= 0 {
            return Err(xr::Result::ERROR_TIME_INVALID);
        }
        let rel = match (locate_in_local(&rt, a)?, locate_in_local(&rt, b)?) {
            (Some(pa), Some(pb)) => Some(pb.inverse().mul(pa)),
            _ => None,
        };
        match rel {
            Some(r) => {
                loc.pose = r.to_xr();
                loc.location_flags = xr::SpaceLocationFlags::ORIENTATION_VALID
                    | xr::SpaceLocationFlags::POSITION_VALID
                    | xr::SpaceLocationFlags::ORIENTATION_TRACKED
                    | xr::SpaceLocationFlags::POSITION_TRACKED;
            }
            None => {
                loc.pose = crate::math::identity_pose();
                loc.location_flags = xr::SpaceLocationFlags::EMPTY;
            }
        }
        // SAFETY: the location's output chain is the app's, well-formed per the spec.
        let vel = unsafe { find_in_out_chain(loc.next, xr::StructureType::SPACE_VELOCITY) }
            as *mut xr::SpaceVelocity;
        // SAFETY: a struct of that type found in the chain.
        if let Some(v) = unsafe { vel.as_mut() } {
            // The trace has no velocities: report "at rest" only where the pose is known.
            let zero = xr::Vector3f {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            };
            v.linear_velocity = zero;
            v.angular_velocity = zero;
            v.velocity_flags = if rel.is_some() {
                xr::SpaceVelocityFlags::LINEAR_VALID | xr::SpaceVelocityFlags::ANGULAR_VALID
            } else {
                xr::SpaceVelocityFlags::EMPTY
            };
        }
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn destroy_space(space: xr::Space) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        rt.spaces
            .remove(&space.into_raw())
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        Ok(xr::Result::SUCCESS)
    })
}
