//! Sessions: lifecycle, the frame loop (wait / begin / end), views and frame capture.

use openxr_sys as xr;
use openxr_sys::Handle;
use serde_json::json;

use crate::capture::{Image, PendingPng, SessionCapture};
use crate::config::Settings;
use crate::ffi::{check_type, find_in_chain, guard, in_ref, out_mut, two_call_with, XrRes};
use crate::gl::{self, format, Binding};
use crate::instance::MAX_LAYERS;
use crate::math::Rigid;
use crate::state::{self, FrameClock, Kind, Runtime, Session, SYSTEM_ID};

pub(crate) extern "system" fn create_session(
    instance: xr::Instance,
    info: *const xr::SessionCreateInfo,
    out: *mut xr::Session,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let i = rt.instance(instance)?;
        // SAFETY: the app's create info and output pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::SESSION_CREATE_INFO)?;
        if info.system_id.into_raw() != SYSTEM_ID {
            return Err(xr::Result::ERROR_SYSTEM_INVALID);
        }
        if !i.opengl_enabled {
            // No graphics API enabled and no headless extension: nothing to bind.
            return Err(xr::Result::ERROR_GRAPHICS_DEVICE_INVALID);
        }
        if !i.gl_requirements_queried {
            return Err(xr::Result::ERROR_GRAPHICS_REQUIREMENTS_CALL_MISSING);
        }
        // SAFETY: the create info's `next` chain is the app's, well-formed per the spec.
        let b = unsafe {
            find_in_chain(
                info.next,
                xr::StructureType::GRAPHICS_BINDING_OPENGL_XLIB_KHR,
            )
        } as *const xr::GraphicsBindingOpenGLXlibKHR;
        // SAFETY: a struct of that type found in the chain.
        let b = unsafe { b.as_ref() }.ok_or(xr::Result::ERROR_GRAPHICS_DEVICE_INVALID)?;
        if b.x_display.is_null() || b.glx_context.is_null() || b.glx_drawable == 0 {
            return Err(xr::Result::ERROR_GRAPHICS_DEVICE_INVALID);
        }
        let settings = i.settings.clone();
        if settings.refuse_session {
            eprintln!("screwsplit test runtime: refusing the session (refuse_session is set)");
            return Err(xr::Result::ERROR_GRAPHICS_DEVICE_INVALID);
        }
        let h = instance.into_raw();
        if rt.sessions.values().any(|s| s.instance == h) {
            return Err(xr::Result::ERROR_LIMIT_REACHED);
        }
        gl::gl()?;
        let binding = Binding {
            display: b.x_display as usize,
            drawable: b.glx_drawable,
            context: b.glx_context as usize,
        };
        let handle = rt.new_handle(Kind::Session);
        let serial = handle & 0xFFFF_FFFF_FFFF;
        rt.sessions.insert(
            handle,
            Session {
                instance: h,
                serial,
                state: xr::SessionState::UNKNOWN,
                running: false,
                exit_requested: false,
                view_config: xr::ViewConfigurationType::PRIMARY_STEREO,
                binding,
                clock: FrameClock::default(),
                frames_ended: 0,
                attached: None,
                profile: 0,
                action_states: Default::default(),
                capture: SessionCapture::new(&settings),
            },
        );
        rt.set_state(handle, xr::SessionState::IDLE);
        rt.set_state(handle, xr::SessionState::READY);
        *out = xr::Session::from_raw(handle);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn destroy_session(session: xr::Session) -> xr::Result {
    guard(|| {
        let pngs = {
            let mut rt = state::lock();
            rt.session(session)?;
            rt.destroy_session(session.into_raw())
                .map(|mut s| s.capture.take_last())
                .unwrap_or_default()
        };
        pngs.into_iter().for_each(PendingPng::write);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn begin_session(
    session: xr::Session,
    info: *const xr::SessionBeginInfo,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let period_ns = settings_of(&rt, session)?.period_ns();
        let s = rt.session_mut(session)?;
        // SAFETY: the app's begin info.
        let info = unsafe { in_ref(info)? };
        check_type(info.ty, xr::StructureType::SESSION_BEGIN_INFO)?;
        if info.primary_view_configuration_type != xr::ViewConfigurationType::PRIMARY_STEREO {
            return Err(xr::Result::ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED);
        }
        if s.running {
            return Err(xr::Result::ERROR_SESSION_RUNNING);
        }
        if s.state != xr::SessionState::READY {
            return Err(xr::Result::ERROR_SESSION_NOT_READY);
        }
        s.running = true;
        s.view_config = info.primary_view_configuration_type;
        s.clock = FrameClock {
            period_ns,
            origin_ns: state::now_ns(),
            ..FrameClock::default()
        };
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn end_session(session: xr::Session) -> xr::Result {
    guard(|| {
        let pngs = {
            let mut rt = state::lock();
            let s = rt.session_mut(session)?;
            if !s.running {
                return Err(xr::Result::ERROR_SESSION_NOT_RUNNING);
            }
            if s.state != xr::SessionState::STOPPING {
                return Err(xr::Result::ERROR_SESSION_NOT_STOPPING);
            }
            s.running = false;
            s.clock = FrameClock::default();
            let exit = s.exit_requested;
            let pngs = s.capture.take_last();
            let h = session.into_raw();
            rt.set_state(h, xr::SessionState::IDLE);
            if exit {
                rt.set_state(h, xr::SessionState::EXITING);
            }
            pngs
        };
        pngs.into_iter().for_each(PendingPng::write);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn request_exit_session(session: xr::Session) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let s = rt.session(session)?;
        if !s.running {
            return Err(xr::Result::ERROR_SESSION_NOT_RUNNING);
        }
        rt.begin_stopping(session.into_raw());
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) fn settings_of(rt: &Runtime, session: xr::Session) -> XrRes<std::sync::Arc<Settings>> {
    let s = rt.session(session)?;
    Ok(rt
        .instances
        .get(&s.instance)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?
        .settings
        .clone())
}

/// Ends every running session of `instance` whose `end_file` exists. A session not yet
/// begun is left alone (ending it then would leave it stuck: `begin_stopping` has no
/// state to go through); the file is checked again on its frames.
pub(crate) fn check_end_file(rt: &mut Runtime, instance: u64) {
    let Some(i) = rt.instances.get(&instance) else {
        return;
    };
    let Some(f) = &i.settings.end_file else {
        return;
    };
    if !f.exists() {
        return;
    }
    let sessions: Vec<u64> = rt
        .sessions
        .iter()
        .filter(|(_, s)| s.instance == instance && s.running && !s.exit_requested)
        .map(|(h, _)| *h)
        .collect();
    for s in sessions {
        rt.begin_stopping(s);
    }
}

pub(crate) extern "system" fn wait_frame(
    session: xr::Session,
    info: *const xr::FrameWaitInfo,
    frame_state: *mut xr::FrameState,
) -> xr::Result {
    guard(|| {
        // SAFETY: the wait info is optional (may be null); the frame state is required.
        let (info, out) = unsafe { (info.as_ref(), out_mut(frame_state)?) };
        if let Some(info) = info {
            check_type(info.ty, xr::StructureType::FRAME_WAIT_INFO)?;
        }
        check_type(out.ty, xr::StructureType::FRAME_STATE)?;
        let (wake, period) = {
            let mut rt = state::lock();
            let instance = rt.session(session)?.instance;
            check_end_file(&mut rt, instance);
            let h = session.into_raw();
            let s = rt.session_mut(session)?;
            if !s.running {
                return Err(xr::Result::ERROR_SESSION_NOT_RUNNING);
            }
            let c = &mut s.clock;
            let now = state::now_ns();
            let due = (now - c.origin_ns).div_euclid(c.period_ns) + 1;
            let index = c.last_index.map_or(due, |l| due.max(l + 1));
            c.last_index = Some(index);
            let wake = c.origin_ns + index * c.period_ns;
            let period = c.period_ns;
            if s.state == xr::SessionState::READY {
                rt.set_state(h, xr::SessionState::SYNCHRONIZED);
            }
            (wake, period)
        };
        let now = state::now_ns();
        if wake > now {
            std::thread::sleep(std::time::Duration::from_nanos((wake - now) as u64));
        }
        let mut rt = state::lock();
        let s = rt.session_mut(session)?;
        let predicted = wake + period;
        s.clock.waited.push_back(predicted);
        while s.clock.waited.len() > 2 {
            s.clock.waited.pop_front();
        }
        out.predicted_display_time = xr::Time::from_nanos(predicted);
        out.predicted_display_period = xr::Duration::from_nanos(period);
        out.should_render =
            (s.state == xr::SessionState::VISIBLE || s.state == xr::SessionState::FOCUSED).into();
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn begin_frame(
    session: xr::Session,
    info: *const xr::FrameBeginInfo,
) -> xr::Result {
    guard(|| {
        // SAFETY: the begin info is optional (may be null).
        if let Some(info) = unsafe { info.as_ref() } {
            check_type(info.ty, xr::StructureType::FRAME_BEGIN_INFO)?;
        }
        let mut rt = state::lock();
        let s = rt.session_mut(session)?;
        if !s.running {
            return Err(xr::Result::ERROR_SESSION_NOT_RUNNING);
        }
        let Some(predicted) = s.clock.waited.pop_front() else {
            return Err(xr::Result::ERROR_CALL_ORDER_INVALID);
        };
        let discarded = s.clock.begun.replace(predicted).is_some();
        Ok(if discarded {
            xr::Result::FRAME_DISCARDED
        } else {
            xr::Result::SUCCESS
        })
    })
}

/// One projection view to read back: swapchain, rect and array layer.
struct Capture {
    swapchain: u64,
    rect: (u32, u32, u32, u32),
    layer: u32,
}

fn check_sub_image(
    rt: &Runtime,
    session: u64,
    sub: &xr::SwapchainSubImage,
) -> XrRes<(u64, (u32, u32, u32, u32))> {
    let h = sub.swapchain.into_raw();
    let sc = rt
        .swapchains
        .get(&h)
        .filter(|c| c.session == session)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if sc.last_released.is_none() {
        return Err(xr::Result::ERROR_LAYER_INVALID);
    }
    let r = sub.image_rect;
    let fits = r.offset.x >= 0
        && r.offset.y >= 0
        && r.extent.width > 0
        && r.extent.height > 0
        && r.offset.x as i64 + r.extent.width as i64 <= sc.width as i64
        && r.offset.y as i64 + r.extent.height as i64 <= sc.height as i64;
    if !fits {
        return Err(xr::Result::ERROR_SWAPCHAIN_RECT_INVALID);
    }
    if sub.image_array_index >= sc.array_size {
        return Err(xr::Result::ERROR_VALIDATION_FAILURE);
    }
    Ok((
        h,
        (
            r.offset.x as u32,
            r.offset.y as u32,
            r.extent.width as u32,
            r.extent.height as u32,
        ),
    ))
}

fn check_space(rt: &Runtime, session: u64, space: xr::Space) -> XrRes<()> {
    match rt.spaces.get(&space.into_raw()) {
        Some(sp) if sp.session == session => Ok(()),
        _ => Err(xr::Result::ERROR_HANDLE_INVALID),
    }
}

pub(crate) extern "system" fn end_frame(
    session: xr::Session,
    info: *const xr::FrameEndInfo,
) -> xr::Result {
    guard(|| {
        // SAFETY: the app's end info.
        let info = unsafe { in_ref(info)? };
        check_type(info.ty, xr::StructureType::FRAME_END_INFO)?;
        let mut pngs = Vec::new();
        let mut rt = state::lock();
        let settings = settings_of(&rt, session)?;
        let h = session.into_raw();
        let s = rt.session(session)?;
        if !s.running {
            return Err(xr::Result::ERROR_SESSION_NOT_RUNNING);
        }
        let Some(predicted) = s.clock.begun else {
            return Err(xr::Result::ERROR_CALL_ORDER_INVALID);
        };
        if info.display_time.as_nanos() <= 0 {
            return Err(xr::Result::ERROR_TIME_INVALID);
        }
        if info.environment_blend_mode != xr::EnvironmentBlendMode::OPAQUE {
            return Err(xr::Result::ERROR_ENVIRONMENT_BLEND_MODE_UNSUPPORTED);
        }
        if info.layer_count > MAX_LAYERS {
            return Err(xr::Result::ERROR_LAYER_LIMIT_EXCEEDED);
        }
        if info.layer_count > 0 && info.layers.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let mut captures: Vec<Capture> = Vec::new();
        let mut layer_types = Vec::new();
        for l in 0..info.layer_count as usize {
            // SAFETY: the app's array of `layer_count` layer pointers.
            let lp = unsafe { *info.layers.add(l) };
            // SAFETY: each layer starts with the XrCompositionLayerBaseHeader fields.
            let base = unsafe { lp.as_ref() }.ok_or(xr::Result::ERROR_LAYER_INVALID)?;
            match base.ty {
                xr::StructureType::COMPOSITION_LAYER_PROJECTION => {
                    // SAFETY: the header's type says this is a projection layer.
                    let p = unsafe { &*(lp as *const xr::CompositionLayerProjection) };
                    check_space(&rt, h, p.space)?;
                    if p.view_count != 2 || p.views.is_null() {
                        return Err(xr::Result::ERROR_VALIDATION_FAILURE);
                    }
                    let mut views = Vec::new();
                    for v in 0..p.view_count as usize {
                        // SAFETY: the layer's array of `view_count` views.
                        let view = unsafe { &*p.views.add(v) };
                        check_type(
                            view.ty,
                            xr::StructureType::COMPOSITION_LAYER_PROJECTION_VIEW,
                        )?;
                        if Rigid::from_xr(&view.pose).is_none() {
                            return Err(xr::Result::ERROR_POSE_INVALID);
                        }
                        let (sc, rect) = check_sub_image(&rt, h, &view.sub_image)?;
                        views.push(Capture {
                            swapchain: sc,
                            rect,
                            layer: view.sub_image.image_array_index,
                        });
                    }
                    if captures.is_empty() {
                        captures = views;
                    }
                    layer_types.push("projection");
                }
                xr::StructureType::COMPOSITION_LAYER_QUAD => {
                    // SAFETY: the header's type says this is a quad layer.
                    let q = unsafe { &*(lp as *const xr::CompositionLayerQuad) };
                    check_space(&rt, h, q.space)?;
                    if Rigid::from_xr(&q.pose).is_none() {
                        return Err(xr::Result::ERROR_POSE_INVALID);
                    }
                    check_sub_image(&rt, h, &q.sub_image)?;
                    layer_types.push("quad");
                }
                _ => return Err(xr::Result::ERROR_LAYER_INVALID),
            }
        }

        let index = s.frames_ended;
        let write = settings.writes_frame(index);
        let keep_last = settings.write_last && settings.out_dir.is_some();
        let mut images: Vec<Image> = Vec::new();
        let mut views_log = Vec::new();
        for (v, c) in captures.iter().enumerate() {
            let Some(sc) = rt.swapchains.get(&c.swapchain) else {
                continue;
            };
            let mut png = None;
            if (write || keep_last) && !format::is_depth(sc.format) {
                let tex = sc.last_released.and_then(|i| sc.textures.get(i).copied());
                if let Some(tex) = tex {
                    let pixels = gl::gl()?.read_texture(
                        &s.binding,
                        sc.target,
                        tex,
                        sc.width,
                        sc.height,
                        sc.array_size,
                        c.layer,
                        format::is_srgb(sc.format),
                    )?;
                    let image = Image::from_pixels(&pixels, sc.width, c.rect);
                    if write {
                        if let Some(path) = s.capture.frame_path(index, v) {
                            png = path.file_name().map(|n| n.to_string_lossy().into_owned());
                            pngs.push(PendingPng {
                                path,
                                image: Image {
                                    width: image.width,
                                    height: image.height,
                                    rgba: image.rgba.clone(),
                                },
                            });
                        }
                    }
                    images.push(image);
                }
            }
            views_log.push(json!({
                "format": sc.format,
                "format_name": format::name(sc.format),
                "srgb": format::is_srgb(sc.format),
                "rect": [c.rect.0, c.rect.1, c.rect.2, c.rect.3],
                "image_index": sc.last_released,
                "png": png,
            }));
        }
        let line = json!({
            "session": s.serial,
            "frame": index,
            "predicted_display_time_ns": predicted,
            "display_time_ns": info.display_time.as_nanos(),
            "submit_time_ns": state::now_ns(),
            "submit_unix_ns": state::unix_ns(),
            "layers": layer_types,
            "views": views_log,
        });

        let s = rt.session_mut(session)?;
        s.capture.log_frame(&line);
        if keep_last && images.len() == captures.len() && !images.is_empty() {
            s.capture.last = images;
        }
        s.clock.begun = None;
        s.frames_ended += 1;
        let ended = s.frames_ended;
        let exit_requested = s.exit_requested;
        if s.state == xr::SessionState::SYNCHRONIZED && !exit_requested {
            rt.set_state(h, xr::SessionState::VISIBLE);
            rt.set_state(h, xr::SessionState::FOCUSED);
        }
        if settings.end_after_frames.is_some_and(|n| ended >= n) && !exit_requested {
            rt.begin_stopping(h);
        }
        let instance = rt.session(session)?.instance;
        check_end_file(&mut rt, instance);
        drop(rt);
        pngs.into_iter().for_each(PendingPng::write);
        Ok(xr::Result::SUCCESS)
    })
}

/// The eye poses in LOCAL space for the session's current frame.
pub(crate) fn eye_poses(rt: &Runtime, session: &Session) -> XrRes<[Rigid; 2]> {
    let i = rt
        .instances
        .get(&session.instance)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    let head = Rigid::from_trace(&i.trace.frame(session.frames_ended).head);
    let half = i.settings.ipd_m / 2.0;
    Ok([-half, half].map(|x| head.mul(Rigid::translation(glam::Vec3::new(x, 0.0, 0.0)))))
}

pub(crate) extern "system" fn locate_views(
    session: xr::Session,
    info: *const xr::ViewLocateInfo,
    view_state: *mut xr::ViewState,
    cap: u32,
    count: *mut u32,
    views: *mut xr::View,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        let settings = settings_of(&rt, session)?;
        let s = rt.session(session)?;
        // SAFETY: the app's locate info and view state pointers.
        let (info, vs) = unsafe { (in_ref(info)?, out_mut(view_state)?) };
        check_type(info.ty, xr::StructureType::VIEW_LOCATE_INFO)?;
        check_type(vs.ty, xr::StructureType::VIEW_STATE)?;
        if info.view_configuration_type != xr::ViewConfigurationType::PRIMARY_STEREO {
            return Err(xr::Result::ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED);
        }
        if info.display_time.as_nanos() <= 0 {
            return Err(xr::Result::ERROR_TIME_INVALID);
        }
        check_space(&rt, session.into_raw(), info.space)?;
        let base = crate::space::locate_in_local(&rt, info.space.into_raw())?;
        let eyes = eye_poses(&rt, s)?;
        let fovs = [settings.fov.left, settings.fov.right];
        let located = base.map(|b| eyes.map(|e| b.inverse().mul(e)));
        vs.view_state_flags = if located.is_some() {
            xr::ViewStateFlags::ORIENTATION_VALID
                | xr::ViewStateFlags::POSITION_VALID
                | xr::ViewStateFlags::ORIENTATION_TRACKED
                | xr::ViewStateFlags::POSITION_TRACKED
        } else {
            xr::ViewStateFlags::EMPTY
        };
        // SAFETY: the app's count and `cap`-element view array.
        unsafe {
            two_call_with(cap, count, views, 2, |v, i| {
                let v = &mut *v;
                check_type(v.ty, xr::StructureType::VIEW)?;
                v.pose = located.map_or_else(crate::math::identity_pose, |l| l[i].to_xr());
                let [l, r, u, d] = fovs[i];
                v.fov = xr::Fovf {
                    angle_left: l,
                    angle_right: r,
                    angle_up: u,
                    angle_down: d,
                };
                Ok(())
            })
        }
    })
}

/// Which space kinds exist, for `xrEnumerateReferenceSpaces`.
pub(crate) const REFERENCE_SPACES: [xr::ReferenceSpaceType; 3] = [
    xr::ReferenceSpaceType::VIEW,
    xr::ReferenceSpaceType::LOCAL,
    xr::ReferenceSpaceType::STAGE,
];
