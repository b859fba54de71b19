//! Actions: action sets, suggested bindings for the known interaction profiles, attaching,
//! syncing from the trace, action states, bound sources and haptics.

use std::ffi::c_char;

use openxr_sys as xr;
use openxr_sys::Handle;

use crate::ffi::{check_type, fixed_str, guard, in_ref, out_mut, two_call, two_call_str, XrRes};
use crate::state::{self, Action, ActionSet, ActionState, Event, Kind, Runtime};
use crate::trace;

/// The top-level user paths a subaction path may name.
pub(crate) const USER_PATHS: &[&str] = &[
    "/user/hand/left",
    "/user/hand/right",
    "/user/head",
    "/user/gamepad",
    "/user/treadmill",
];

const HANDS: [&str; 2] = ["/user/hand/left", "/user/hand/right"];

/// A component's value type.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Comp {
    Bool,
    Float,
    Vec2,
    Pose,
    Haptic,
}

/// Which hands have a component: 1 left, 2 right, 3 both.
type Hands = u8;
const L: Hands = 1;
const R: Hands = 2;
const B: Hands = 3;

/// An interaction profile: its path (without `/interaction_profiles/`), a readable name,
/// and its components per hand.
struct Profile {
    name: &'static str,
    display: &'static str,
    comps: &'static [(Hands, &'static str, Comp)],
}

use Comp::{Bool as Bo, Float as Fl, Haptic as Ha, Pose as Po, Vec2 as V2};

const POSES: [(Hands, &str, Comp); 3] = [
    (B, "/input/grip/pose", Po),
    (B, "/input/aim/pose", Po),
    (B, "/output/haptic", Ha),
];

static PROFILES: &[Profile] = &[
    Profile {
        name: "khr/simple_controller",
        display: "Simple Controller",
        comps: &[
            (B, "/input/select/click", Bo),
            (B, "/input/menu/click", Bo),
            POSES[0],
            POSES[1],
            POSES[2],
        ],
    },
    Profile {
        name: "oculus/touch_controller",
        display: "Oculus Touch Controller",
        comps: &[
            (L, "/input/x/click", Bo),
            (L, "/input/x/touch", Bo),
            (L, "/input/y/click", Bo),
            (L, "/input/y/touch", Bo),
            (L, "/input/menu/click", Bo),
            (R, "/input/a/click", Bo),
            (R, "/input/a/touch", Bo),
            (R, "/input/b/click", Bo),
            (R, "/input/b/touch", Bo),
            (R, "/input/system/click", Bo),
            (B, "/input/squeeze/value", Fl),
            (B, "/input/trigger/value", Fl),
            (B, "/input/trigger/touch", Bo),
            (B, "/input/thumbstick", V2),
            (B, "/input/thumbstick/x", Fl),
            (B, "/input/thumbstick/y", Fl),
            (B, "/input/thumbstick/click", Bo),
            (B, "/input/thumbstick/touch", Bo),
            (B, "/input/thumbrest/touch", Bo),
            POSES[0],
            POSES[1],
            POSES[2],
        ],
    },
    Profile {
        name: "valve/index_controller",
        display: "Index Controller",
        comps: &[
            (B, "/input/system/click", Bo),
            (B, "/input/system/touch", Bo),
            (B, "/input/a/click", Bo),
            (B, "/input/a/touch", Bo),
            (B, "/input/b/click", Bo),
            (B, "/input/b/touch", Bo),
            (B, "/input/squeeze/value", Fl),
            (B, "/input/squeeze/force", Fl),
            (B, "/input/trigger/click", Bo),
            (B, "/input/trigger/value", Fl),
            (B, "/input/trigger/touch", Bo),
            (B, "/input/thumbstick", V2),
            (B, "/input/thumbstick/x", Fl),
            (B, "/input/thumbstick/y", Fl),
            (B, "/input/thumbstick/click", Bo),
            (B, "/input/thumbstick/touch", Bo),
            (B, "/input/trackpad", V2),
            (B, "/input/trackpad/x", Fl),
            (B, "/input/trackpad/y", Fl),
            (B, "/input/trackpad/force", Fl),
            (B, "/input/trackpad/touch", Bo),
            POSES[0],
            POSES[1],
            POSES[2],
        ],
    },
    Profile {
        name: "htc/vive_controller",
        display: "Vive Controller",
        comps: &[
            (B, "/input/system/click", Bo),
            (B, "/input/squeeze/click", Bo),
            (B, "/input/menu/click", Bo),
            (B, "/input/trigger/click", Bo),
            (B, "/input/trigger/value", Fl),
            (B, "/input/trackpad", V2),
            (B, "/input/trackpad/x", Fl),
            (B, "/input/trackpad/y", Fl),
            (B, "/input/trackpad/click", Bo),
            (B, "/input/trackpad/touch", Bo),
            POSES[0],
            POSES[1],
            POSES[2],
        ],
    },
    Profile {
        name: "microsoft/motion_controller",
        display: "Mixed Reality Motion Controller",
        comps: &[
            (B, "/input/menu/click", Bo),
            (B, "/input/squeeze/click", Bo),
            (B, "/input/trigger/value", Fl),
            (B, "/input/thumbstick", V2),
            (B, "/input/thumbstick/x", Fl),
            (B, "/input/thumbstick/y", Fl),
            (B, "/input/thumbstick/click", Bo),
            (B, "/input/trackpad", V2),
            (B, "/input/trackpad/x", Fl),
            (B, "/input/trackpad/y", Fl),
            (B, "/input/trackpad/click", Bo),
            (B, "/input/trackpad/touch", Bo),
            POSES[0],
            POSES[1],
            POSES[2],
        ],
    },
];

const PROFILE_PREFIX: &str = "/interaction_profiles/";

fn profile(path: &str) -> Option<&'static Profile> {
    let name = path.strip_prefix(PROFILE_PREFIX)?;
    PROFILES.iter().find(|p| p.name == name)
}

/// A binding path resolved against a profile: the hand and the full component path (an
/// identifier-only path such as `.../input/trigger` resolves to the component an action
/// of type `ty` reads: `value` for floats, `click` for booleans, `pose` for poses).
fn resolve(
    p: &Profile,
    binding: &str,
    ty: Option<xr::ActionType>,
) -> Option<(usize, String, Comp)> {
    let (hand, rest) = HANDS
        .iter()
        .enumerate()
        .find_map(|(i, h)| binding.strip_prefix(h).map(|r| (i, r)))?;
    let mask = 1u8 << hand;
    let comps = || p.comps.iter().filter(move |c| c.0 & mask != 0);
    if let Some(c) = comps().find(|c| c.1 == rest) {
        return Some((hand, c.1.to_owned(), c.2));
    }
    // An identifier: pick its component for the action's type.
    let prefix = format!("{rest}/");
    let children: Vec<_> = comps().filter(|c| c.1.starts_with(&prefix)).collect();
    if children.is_empty() {
        return None;
    }
    let order: &[&str] = match ty {
        Some(xr::ActionType::BOOLEAN_INPUT) => &["click", "value", "touch"],
        Some(xr::ActionType::POSE_INPUT) => &["pose"],
        _ => &["value", "click", "force", "pose"],
    };
    order
        .iter()
        .find_map(|leaf| children.iter().find(|c| c.1[prefix.len()..] == **leaf))
        .or(children.first())
        .map(|c| (hand, c.1.to_owned(), c.2))
}

/// A component's value from the trace.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Val {
    B(bool),
    F(f32),
    V([f32; 2]),
    Pose(bool),
    Haptic,
}

fn read(hand: &trace::Hand, comp: &str, kind: Comp) -> Val {
    let [x, y] = hand.thumbstick;
    match comp {
        "/input/select/click" | "/input/trigger/click" => Val::B(hand.trigger > 0.5),
        "/input/trigger/value" => Val::F(hand.trigger),
        "/input/trigger/touch" => Val::B(hand.trigger > 0.0),
        "/input/squeeze/value" | "/input/squeeze/force" => Val::F(hand.squeeze),
        "/input/squeeze/click" => Val::B(hand.squeeze > 0.5),
        "/input/thumbstick" | "/input/trackpad" => Val::V([x, y]),
        "/input/thumbstick/x" | "/input/trackpad/x" => Val::F(x),
        "/input/thumbstick/y" | "/input/trackpad/y" => Val::F(y),
        "/input/thumbstick/touch" | "/input/trackpad/touch" => Val::B(x != 0.0 || y != 0.0),
        "/input/menu/click" => Val::B(hand.menu),
        "/input/grip/pose" => Val::Pose(false),
        "/input/aim/pose" => Val::Pose(true),
        _ => match kind {
            Comp::Float => Val::F(0.0),
            Comp::Vec2 => Val::V([0.0, 0.0]),
            Comp::Pose => Val::Pose(false),
            Comp::Haptic => Val::Haptic,
            Comp::Bool => Val::B(false),
        },
    }
}

/// Whether a component of this kind can feed an action of type `ty`.
fn compatible(kind: Comp, ty: xr::ActionType) -> bool {
    match ty {
        xr::ActionType::BOOLEAN_INPUT | xr::ActionType::FLOAT_INPUT => {
            matches!(kind, Comp::Bool | Comp::Float)
        }
        xr::ActionType::VECTOR2F_INPUT => kind == Comp::Vec2,
        xr::ActionType::POSE_INPUT => kind == Comp::Pose,
        xr::ActionType::VIBRATION_OUTPUT => kind == Comp::Haptic,
        _ => false,
    }
}

/// Checks a subaction path argument: `XR_NULL_PATH`, or one of the action's.
pub(crate) fn check_subaction(
    rt: &Runtime,
    instance: u64,
    action_subs: &[u64],
    sub: u64,
) -> XrRes<()> {
    if sub == 0 {
        return Ok(());
    }
    let i = rt
        .instances
        .get(&instance)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if i.paths.get(sub).is_none() {
        return Err(xr::Result::ERROR_PATH_INVALID);
    }
    if !action_subs.contains(&sub) {
        return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
    }
    Ok(())
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.bytes().all(|b| {
            b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_' || b == b'.'
        })
}

pub(crate) extern "system" fn create_action_set(
    instance: xr::Instance,
    info: *const xr::ActionSetCreateInfo,
    out: *mut xr::ActionSet,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        rt.instance(instance)?;
        // SAFETY: the app's create info and output pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::ACTION_SET_CREATE_INFO)?;
        let name = fixed_str(&info.action_set_name)
            .filter(|n| valid_name(n))
            .ok_or(xr::Result::ERROR_NAME_INVALID)?;
        let localized = fixed_str(&info.localized_action_set_name)
            .filter(|n| !n.is_empty())
            .ok_or(xr::Result::ERROR_LOCALIZED_NAME_INVALID)?;
        let h = instance.into_raw();
        let mine = || rt.action_sets.values().filter(|s| s.instance == h);
        if mine().any(|s| s.name == name) {
            return Err(xr::Result::ERROR_NAME_DUPLICATED);
        }
        if mine().any(|s| s.localized == localized) {
            return Err(xr::Result::ERROR_LOCALIZED_NAME_DUPLICATED);
        }
        let set = rt.new_handle(Kind::ActionSet);
        rt.action_sets.insert(
            set,
            ActionSet {
                instance: h,
                name,
                localized,
                attached: false,
            },
        );
        *out = xr::ActionSet::from_raw(set);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn destroy_action_set(set: xr::ActionSet) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let h = set.into_raw();
        rt.action_sets
            .remove(&h)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        rt.actions.retain(|_, a| a.set != h);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn create_action(
    set: xr::ActionSet,
    info: *const xr::ActionCreateInfo,
    out: *mut xr::Action,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let sh = set.into_raw();
        let s = rt
            .action_sets
            .get(&sh)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let instance = s.instance;
        // SAFETY: the app's create info and output pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::ACTION_CREATE_INFO)?;
        if s.attached {
            return Err(xr::Result::ERROR_ACTIONSETS_ALREADY_ATTACHED);
        }
        let ty = info.action_type;
        if ![
            xr::ActionType::BOOLEAN_INPUT,
            xr::ActionType::FLOAT_INPUT,
            xr::ActionType::VECTOR2F_INPUT,
            xr::ActionType::POSE_INPUT,
            xr::ActionType::VIBRATION_OUTPUT,
        ]
        .contains(&ty)
        {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let name = fixed_str(&info.action_name)
            .filter(|n| valid_name(n))
            .ok_or(xr::Result::ERROR_NAME_INVALID)?;
        let localized = fixed_str(&info.localized_action_name)
            .filter(|n| !n.is_empty())
            .ok_or(xr::Result::ERROR_LOCALIZED_NAME_INVALID)?;
        let siblings = || rt.actions.values().filter(|a| a.set == sh);
        if siblings().any(|a| a.name == name) {
            return Err(xr::Result::ERROR_NAME_DUPLICATED);
        }
        if siblings().any(|a| a.localized == localized) {
            return Err(xr::Result::ERROR_LOCALIZED_NAME_DUPLICATED);
        }
        let n = info.count_subaction_paths as usize;
        if n > 0 && info.subaction_paths.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let i = rt
            .instances
            .get(&instance)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let mut subs = Vec::with_capacity(n);
        for k in 0..n {
            // SAFETY: the app's array of `count_subaction_paths` paths.
            let p = unsafe { *info.subaction_paths.add(k) }.into_raw();
            let s = i.paths.get(p).ok_or(xr::Result::ERROR_PATH_INVALID)?;
            if !USER_PATHS.contains(&s) || subs.contains(&p) {
                return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
            }
            subs.push(p);
        }
        let a = rt.new_handle(Kind::Action);
        rt.actions.insert(
            a,
            Action {
                set: sh,
                instance,
                name,
                localized,
                ty,
                subactions: subs,
            },
        );
        *out = xr::Action::from_raw(a);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn destroy_action(action: xr::Action) -> xr::Result {
    guard(|| {
        state::lock()
            .actions
            .remove(&action.into_raw())
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn suggest_interaction_profile_bindings(
    instance: xr::Instance,
    suggested: *const xr::InteractionProfileSuggestedBinding,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let h = instance.into_raw();
        let i = rt.instance(instance)?;
        // SAFETY: the app's suggestion struct.
        let sb = unsafe { in_ref(suggested)? };
        check_type(
            sb.ty,
            xr::StructureType::INTERACTION_PROFILE_SUGGESTED_BINDING,
        )?;
        if sb.count_suggested_bindings == 0 || sb.suggested_bindings.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        if i.any_attached {
            return Err(xr::Result::ERROR_ACTIONSETS_ALREADY_ATTACHED);
        }
        let pp = sb.interaction_profile.into_raw();
        let ps = i.paths.get(pp).ok_or(xr::Result::ERROR_PATH_INVALID)?;
        let prof = profile(ps).ok_or(xr::Result::ERROR_PATH_UNSUPPORTED)?;
        let mut list = Vec::new();
        for k in 0..sb.count_suggested_bindings as usize {
            // SAFETY: the app's array of `count_suggested_bindings` bindings.
            let b = unsafe { *sb.suggested_bindings.add(k) };
            let a = rt
                .actions
                .get(&b.action.into_raw())
                .filter(|a| a.instance == h)
                .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
            let bp = b.binding.into_raw();
            let bs = i.paths.get(bp).ok_or(xr::Result::ERROR_PATH_INVALID)?;
            if resolve(prof, bs, Some(a.ty)).is_none() {
                return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
            }
            list.push((b.action.into_raw(), bp));
        }
        rt.instance_mut(instance)?.suggested.insert(pp, list);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn attach_session_action_sets(
    session: xr::Session,
    info: *const xr::SessionActionSetsAttachInfo,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let s = rt.session(session)?;
        let instance = s.instance;
        // SAFETY: the app's attach info.
        let info = unsafe { in_ref(info)? };
        check_type(info.ty, xr::StructureType::SESSION_ACTION_SETS_ATTACH_INFO)?;
        if s.attached.is_some() {
            return Err(xr::Result::ERROR_ACTIONSETS_ALREADY_ATTACHED);
        }
        if info.count_action_sets == 0 || info.action_sets.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let mut sets = Vec::new();
        for k in 0..info.count_action_sets as usize {
            // SAFETY: the app's array of `count_action_sets` handles.
            let h = unsafe { *info.action_sets.add(k) }.into_raw();
            match rt.action_sets.get(&h) {
                Some(a) if a.instance == instance => sets.push(h),
                _ => return Err(xr::Result::ERROR_HANDLE_INVALID),
            }
        }
        // The controllers in use: the setting's profile, if the app suggested bindings for
        // it (and any of them are actions of the attached sets).
        let i = rt
            .instances
            .get(&instance)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let wanted = i.settings.profile_name().unwrap_or("khr/simple_controller");
        let profile = i
            .paths
            .lookup(&format!("{PROFILE_PREFIX}{wanted}"))
            .filter(|p| {
                i.suggested.get(p).is_some_and(|l| {
                    l.iter()
                        .any(|(a, _)| rt.actions.get(a).is_some_and(|a| sets.contains(&a.set)))
                })
            })
            .unwrap_or(0);
        for h in &sets {
            if let Some(a) = rt.action_sets.get_mut(h) {
                a.attached = true;
            }
        }
        let sh = session.into_raw();
        let s = rt.session_mut(session)?;
        s.attached = Some(sets);
        s.profile = profile;
        let i = rt.instance_mut_raw(instance)?;
        i.any_attached = true;
        if profile != 0 {
            i.events.push_back(Event::ProfileChanged { session: sh });
        }
        Ok(xr::Result::SUCCESS)
    })
}

impl Runtime {
    fn instance_mut_raw(&mut self, h: u64) -> XrRes<&mut state::Instance> {
        self.instances
            .get_mut(&h)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)
    }
}

pub(crate) extern "system" fn get_current_interaction_profile(
    session: xr::Session,
    top_level: xr::Path,
    out: *mut xr::InteractionProfileState,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        let s = rt.session(session)?;
        let i = rt
            .instances
            .get(&s.instance)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        // SAFETY: the app's output struct.
        let out = unsafe { out_mut(out)? };
        check_type(out.ty, xr::StructureType::INTERACTION_PROFILE_STATE)?;
        let Some(attached) = &s.attached else {
            return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
        };
        let _ = attached;
        let user = i
            .paths
            .get(top_level.into_raw())
            .ok_or(xr::Result::ERROR_PATH_INVALID)?;
        if !USER_PATHS.contains(&user) {
            return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
        }
        let p = if HANDS.contains(&user) { s.profile } else { 0 };
        out.interaction_profile = xr::Path::from_raw(p);
        Ok(xr::Result::SUCCESS)
    })
}

/// The current profile's bindings of `action` that can feed it: (hand, component, kind).
fn sources(rt: &Runtime, session: &state::Session, action: u64) -> Vec<(usize, String, Comp)> {
    let (Some(i), Some(a)) = (rt.instances.get(&session.instance), rt.actions.get(&action)) else {
        return Vec::new();
    };
    let Some(prof) = i.paths.get(session.profile).and_then(profile) else {
        return Vec::new();
    };
    let Some(list) = i.suggested.get(&session.profile) else {
        return Vec::new();
    };
    list.iter()
        .filter(|(act, _)| *act == action)
        .filter_map(|(_, b)| resolve(prof, i.paths.get(*b)?, Some(a.ty)))
        .filter(|(_, _, kind)| compatible(*kind, a.ty))
        .collect()
}

pub(crate) extern "system" fn sync_actions(
    session: xr::Session,
    info: *const xr::ActionsSyncInfo,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let s = rt.session(session)?;
        // SAFETY: the app's sync info.
        let info = unsafe { in_ref(info)? };
        check_type(info.ty, xr::StructureType::ACTIONS_SYNC_INFO)?;
        let Some(attached) = s.attached.clone() else {
            return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
        };
        let i = rt
            .instances
            .get(&s.instance)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let n = info.count_active_action_sets as usize;
        if n > 0 && info.active_action_sets.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        // Per action set: which hands it is active for (bit 0 left, bit 1 right).
        let mut active: Vec<(u64, u8)> = Vec::new();
        for k in 0..n {
            // SAFETY: the app's array of `count_active_action_sets` entries.
            let a = unsafe { *info.active_action_sets.add(k) };
            let set = a.action_set.into_raw();
            if !rt.action_sets.contains_key(&set) {
                return Err(xr::Result::ERROR_HANDLE_INVALID);
            }
            if !attached.contains(&set) {
                return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
            }
            let sub = a.subaction_path.into_raw();
            let mask = if sub == 0 {
                3
            } else {
                let p = i.paths.get(sub).ok_or(xr::Result::ERROR_PATH_INVALID)?;
                if !USER_PATHS.contains(&p) {
                    return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
                }
                HANDS.iter().position(|h| *h == p).map_or(0, |h| 1u8 << h)
            };
            match active.iter_mut().find(|(s, _)| *s == set) {
                Some((_, m)) => *m |= mask,
                None => active.push((set, mask)),
            }
        }
        let focused = s.state == xr::SessionState::FOCUSED;
        let frame = i.trace.frame(s.frames_ended);
        let hands = [frame.left, frame.right];
        let now = state::now_ns();
        let mut updates = Vec::new();
        let actions: Vec<(u64, &Action)> = rt
            .actions
            .iter()
            .filter(|(_, a)| attached.contains(&a.set))
            .map(|(h, a)| (*h, a))
            .collect();
        for (ah, a) in actions {
            let mask = active
                .iter()
                .find(|(s, _)| *s == a.set)
                .map_or(0, |(_, m)| *m);
            let srcs = sources(&rt, s, ah);
            let mut keys = vec![0u64];
            keys.extend(&a.subactions);
            for key in keys {
                let key_hand = if key == 0 {
                    None
                } else {
                    i.paths
                        .get(key)
                        .and_then(|p| HANDS.iter().position(|h| *h == p))
                        .map(Some)
                        .unwrap_or(Some(usize::MAX))
                };
                let live: Vec<&(usize, String, Comp)> = srcs
                    .iter()
                    .filter(|(h, _, _)| key_hand.is_none_or(|k| k == *h))
                    .filter(|(h, _, _)| mask & (1 << h) != 0 && hands[*h].active && focused)
                    .collect();
                let old = s.action_states.get(&(ah, key)).copied().unwrap_or_default();
                let mut st = ActionState {
                    active: !live.is_empty(),
                    last_change: old.last_change,
                    ..ActionState::default()
                };
                for (h, comp, kind) in &live {
                    match read(&hands[*h], comp, *kind) {
                        Val::B(b) => {
                            st.b |= b;
                            st.f = st.f.max(if b { 1.0 } else { 0.0 });
                        }
                        Val::F(f) => {
                            st.b |= f > 0.5;
                            st.f = if f.abs() > st.f.abs() { f } else { st.f };
                        }
                        Val::V(v) => {
                            if v[0].hypot(v[1]) > st.v[0].hypot(st.v[1]) {
                                st.v = v;
                            }
                        }
                        Val::Pose(aim) => {
                            if st.pose.is_none() {
                                st.pose = Some((*h, aim));
                            }
                        }
                        Val::Haptic => {}
                    }
                }
                if a.ty == xr::ActionType::BOOLEAN_INPUT {
                    st.f = 0.0;
                }
                let value_changed = st.b != old.b || st.f != old.f || st.v != old.v;
                st.changed = st.active && old.active && value_changed;
                if st.active && (!old.active || value_changed) {
                    st.last_change = now;
                }
                updates.push(((ah, key), st));
            }
        }
        let s = rt.session_mut(session)?;
        s.action_states.clear();
        s.action_states.extend(updates);
        Ok(if focused {
            xr::Result::SUCCESS
        } else {
            xr::Result::SESSION_NOT_FOCUSED
        })
    })
}

/// Checks a get-state call; returns the state of (action, subaction).
fn action_state(
    session: xr::Session,
    info: *const xr::ActionStateGetInfo,
    want: xr::ActionType,
) -> XrRes<ActionState> {
    let rt = state::lock();
    let s = rt.session(session)?;
    // SAFETY: the app's get info.
    let info = unsafe { in_ref(info)? };
    check_type(info.ty, xr::StructureType::ACTION_STATE_GET_INFO)?;
    let ah = info.action.into_raw();
    let a = rt
        .actions
        .get(&ah)
        .filter(|a| a.instance == s.instance)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if !s.attached.as_ref().is_some_and(|l| l.contains(&a.set)) {
        return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
    }
    if a.ty != want {
        return Err(xr::Result::ERROR_ACTION_TYPE_MISMATCH);
    }
    let sub = info.subaction_path.into_raw();
    check_subaction(&rt, s.instance, &a.subactions, sub)?;
    Ok(s.action_states.get(&(ah, sub)).copied().unwrap_or_default())
}

pub(crate) extern "system" fn get_action_state_boolean(
    session: xr::Session,
    info: *const xr::ActionStateGetInfo,
    out: *mut xr::ActionStateBoolean,
) -> xr::Result {
    guard(|| {
        let st = action_state(session, info, xr::ActionType::BOOLEAN_INPUT)?;
        // SAFETY: the app's output struct.
        let out = unsafe { out_mut(out)? };
        check_type(out.ty, xr::StructureType::ACTION_STATE_BOOLEAN)?;
        out.current_state = st.b.into();
        out.changed_since_last_sync = st.changed.into();
        out.last_change_time = xr::Time::from_nanos(st.last_change);
        out.is_active = st.active.into();
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn get_action_state_float(
    session: xr::Session,
    info: *const xr::ActionStateGetInfo,
    out: *mut xr::ActionStateFloat,
) -> xr::Result {
    guard(|| {
        let st = action_state(session, info, xr::ActionType::FLOAT_INPUT)?;
        // SAFETY: the app's output struct.
        let out = unsafe { out_mut(out)? };
        check_type(out.ty, xr::StructureType::ACTION_STATE_FLOAT)?;
        out.current_state = st.f;
        out.changed_since_last_sync = st.changed.into();
        out.last_change_time = xr::Time::from_nanos(st.last_change);
        out.is_active = st.active.into();
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn get_action_state_vector2f(
    session: xr::Session,
    info: *const xr::ActionStateGetInfo,
    out: *mut xr::ActionStateVector2f,
) -> xr::Result {
    guard(|| {
        let st = action_state(session, info, xr::ActionType::VECTOR2F_INPUT)?;
        // SAFETY: the app's output struct.
        let out = unsafe { out_mut(out)? };
        check_type(out.ty, xr::StructureType::ACTION_STATE_VECTOR2F)?;
        out.current_state = xr::Vector2f {
            x: st.v[0],
            y: st.v[1],
        };
        out.changed_since_last_sync = st.changed.into();
        out.last_change_time = xr::Time::from_nanos(st.last_change);
        out.is_active = st.active.into();
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn get_action_state_pose(
    session: xr::Session,
    info: *const xr::ActionStateGetInfo,
    out: *mut xr::ActionStatePose,
) -> xr::Result {
    guard(|| {
        let st = action_state(session, info, xr::ActionType::POSE_INPUT)?;
        // SAFETY: the app's output struct.
        let out = unsafe { out_mut(out)? };
        check_type(out.ty, xr::StructureType::ACTION_STATE_POSE)?;
        out.is_active = st.active.into();
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn enumerate_bound_sources_for_action(
    session: xr::Session,
    info: *const xr::BoundSourcesForActionEnumerateInfo,
    cap: u32,
    count: *mut u32,
    out: *mut xr::Path,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let s = rt.session(session)?;
        let instance = s.instance;
        // SAFETY: the app's enumerate info.
        let info = unsafe { in_ref(info)? };
        check_type(
            info.ty,
            xr::StructureType::BOUND_SOURCES_FOR_ACTION_ENUMERATE_INFO,
        )?;
        let ah = info.action.into_raw();
        let a = rt
            .actions
            .get(&ah)
            .filter(|a| a.instance == instance)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        if !s.attached.as_ref().is_some_and(|l| l.contains(&a.set)) {
            return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
        }
        let mut names: Vec<String> = sources(&rt, s, ah)
            .into_iter()
            .map(|(h, comp, _)| format!("{}{comp}", HANDS[h]))
            .collect();
        names.dedup();
        let i = rt.instance_mut_raw(instance)?;
        let paths: Vec<xr::Path> = names
            .iter()
            .map(|n| xr::Path::from_raw(i.paths.intern(n)))
            .collect();
        // SAFETY: the app's count and array pointers.
        unsafe { two_call(cap, count, out, &paths) }
    })
}

fn title(s: &str) -> String {
    s.split(['/', '_'])
        .filter(|w| !w.is_empty())
        .map(|w| {
            let mut c = w.chars();
            match c.next() {
                Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
                None => String::new(),
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

pub(crate) extern "system" fn get_input_source_localized_name(
    session: xr::Session,
    info: *const xr::InputSourceLocalizedNameGetInfo,
    cap: u32,
    count: *mut u32,
    buf: *mut c_char,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        let s = rt.session(session)?;
        // SAFETY: the app's get info.
        let info = unsafe { in_ref(info)? };
        check_type(
            info.ty,
            xr::StructureType::INPUT_SOURCE_LOCALIZED_NAME_GET_INFO,
        )?;
        if info.which_components.is_empty() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let i = rt
            .instances
            .get(&s.instance)
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let path = i
            .paths
            .get(info.source_path.into_raw())
            .ok_or(xr::Result::ERROR_PATH_INVALID)?;
        let (hand, rest) = HANDS
            .iter()
            .enumerate()
            .find_map(|(k, h)| path.strip_prefix(h).map(|r| (k, r)))
            .ok_or(xr::Result::ERROR_PATH_UNSUPPORTED)?;
        let prof = i.paths.get(s.profile).and_then(profile);
        let mut parts = Vec::new();
        let w = info.which_components;
        if w.contains(xr::InputSourceLocalizedNameFlags::USER_PATH) {
            parts.push(if hand == 0 { "Left Hand" } else { "Right Hand" }.to_owned());
        }
        if w.contains(xr::InputSourceLocalizedNameFlags::INTERACTION_PROFILE) {
            if let Some(p) = prof {
                parts.push(p.display.to_owned());
            }
        }
        if w.contains(xr::InputSourceLocalizedNameFlags::COMPONENT) && !rest.is_empty() {
            let c = rest
                .strip_prefix("/input/")
                .or_else(|| rest.strip_prefix("/output/"))
                .unwrap_or(rest);
            parts.push(title(c));
        }
        // SAFETY: the app's count and `cap`-byte buffer.
        unsafe { two_call_str(cap, count, buf, &parts.join(" ")) }
    })
}

fn check_haptic_action(session: xr::Session, info: *const xr::HapticActionInfo) -> XrRes<bool> {
    let rt = state::lock();
    let s = rt.session(session)?;
    // SAFETY: the app's haptic action info.
    let info = unsafe { in_ref(info)? };
    check_type(info.ty, xr::StructureType::HAPTIC_ACTION_INFO)?;
    let a = rt
        .actions
        .get(&info.action.into_raw())
        .filter(|a| a.instance == s.instance)
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if !s.attached.as_ref().is_some_and(|l| l.contains(&a.set)) {
        return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
    }
    if a.ty != xr::ActionType::VIBRATION_OUTPUT {
        return Err(xr::Result::ERROR_ACTION_TYPE_MISMATCH);
    }
    check_subaction(
        &rt,
        s.instance,
        &a.subactions,
        info.subaction_path.into_raw(),
    )?;
    Ok(s.state == xr::SessionState::FOCUSED)
}

pub(crate) extern "system" fn apply_haptic_feedback(
    session: xr::Session,
    info: *const xr::HapticActionInfo,
    haptic: *const xr::HapticBaseHeader,
) -> xr::Result {
    guard(|| {
        let focused = check_haptic_action(session, info)?;
        // SAFETY: the app's haptic struct (starts with the base header).
        let h = unsafe { in_ref(haptic)? };
        check_type(h.ty, xr::StructureType::HAPTIC_VIBRATION)?;
        Ok(if focused {
            xr::Result::SUCCESS
        } else {
            xr::Result::SESSION_NOT_FOCUSED
        })
    })
}

pub(crate) extern "system" fn stop_haptic_feedback(
    session: xr::Session,
    info: *const xr::HapticActionInfo,
) -> xr::Result {
    guard(|| {
        let focused = check_haptic_action(session, info)?;
        Ok(if focused {
            xr::Result::SUCCESS
        } else {
            xr::Result::SESSION_NOT_FOCUSED
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::well_formed_path;

    #[test]
    fn every_profile_path_is_well_formed() {
        for p in PROFILES {
            assert!(well_formed_path(&format!("{PROFILE_PREFIX}{}", p.name)));
            for (_, c, _) in p.comps {
                assert!(well_formed_path(&format!("/user/hand/left{c}")), "{c}");
            }
        }
        for o in crate::config::OFFERED_PROFILES {
            assert!(profile(&format!("{PROFILE_PREFIX}{o}")).is_some(), "{o}");
        }
    }

    #[test]
    fn bindings_resolve_per_hand_and_identifier() {
        let touch = profile("/interaction_profiles/oculus/touch_controller").unwrap();
        assert!(resolve(touch, "/user/hand/left/input/menu/click", None).is_some());
        assert!(
            resolve(touch, "/user/hand/right/input/menu/click", None).is_none(),
            "the touch controller's menu button is on the left only"
        );
        let (h, c, k) = resolve(
            touch,
            "/user/hand/right/input/trigger",
            Some(xr::ActionType::FLOAT_INPUT),
        )
        .unwrap();
        assert_eq!((h, c.as_str(), k), (1, "/input/trigger/value", Comp::Float));
        let (_, c, _) = resolve(
            touch,
            "/user/hand/left/input/grip",
            Some(xr::ActionType::POSE_INPUT),
        )
        .unwrap();
        assert_eq!(c, "/input/grip/pose");
        let simple = profile("/interaction_profiles/khr/simple_controller").unwrap();
        assert!(resolve(simple, "/user/hand/left/input/trigger/value", None).is_none());
        assert!(resolve(simple, "/user/head/input/select/click", None).is_none());
    }

    #[test]
    fn trace_values_map_to_components() {
        let mut h = trace::Hand::resting(1.0);
        h.trigger = 0.7;
        h.squeeze = 0.2;
        h.thumbstick = [0.5, -0.25];
        h.menu = true;
        assert_eq!(read(&h, "/input/select/click", Comp::Bool), Val::B(true));
        assert_eq!(read(&h, "/input/trigger/value", Comp::Float), Val::F(0.7));
        assert_eq!(read(&h, "/input/squeeze/click", Comp::Bool), Val::B(false));
        assert_eq!(
            read(&h, "/input/thumbstick", Comp::Vec2),
            Val::V([0.5, -0.25])
        );
        assert_eq!(read(&h, "/input/menu/click", Comp::Bool), Val::B(true));
        assert_eq!(read(&h, "/input/a/click", Comp::Bool), Val::B(false));
        assert!(compatible(Comp::Float, xr::ActionType::BOOLEAN_INPUT));
        assert!(!compatible(Comp::Vec2, xr::ActionType::FLOAT_INPUT));
        assert_eq!(title("select/click"), "Select Click");
    }
}
