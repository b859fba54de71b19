//! The document host: a panicking command is caught, two front ends share one document and
//! one history, cancel stops a request, the recovery file follows every front end's
//! commands, and a stopped host answers instead of hanging.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use glam::DVec3;
use screwsplit_core::contour::Section;
use screwsplit_core::document::{Command, PartId, Project};
use screwsplit_core::host::{
    Host, HostConfig, HostError, HostHandle, Origin, Outcome, Request, Snapshot,
};
use screwsplit_core::open;
use screwsplit_core::pipeline::CutParams;

const WAIT: Duration = Duration::from_secs(120);

fn arm() -> CutParams {
    CutParams::new(Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap())
}

fn head() -> CutParams {
    CutParams::new(Section::new(DVec3::new(0.0, 75.0, 0.0), DVec3::Y, 60.0).unwrap())
}

fn add(p: CutParams) -> Command {
    Command::AddCut {
        params: p,
        target: None,
    }
}

fn rename(part: &str, name: &str) -> Command {
    Command::RenamePart {
        part: part.parse().unwrap(),
        name: name.into(),
    }
}

fn demo_host(config: HostConfig) -> Host {
    let s = open::open_model(open::DEMO_ARG, None, Default::default()).unwrap();
    Host::spawn(
        s,
        Origin {
            model: open::DEMO_ARG.into(),
            ..Origin::default()
        },
        config,
    )
}

fn run(h: &mut HostHandle, r: Request) -> Result<Outcome, HostError> {
    let t = h.send(r);
    h.wait(t, WAIT).expect("a reply").result
}

fn tmp(name: &str) -> crate::support::Scratch {
    crate::support::Scratch::dir(&format!("host-{name}"))
}

#[test]
fn a_panicking_command_is_caught_and_the_host_stays_usable() {
    // Test-only hook: renaming a part to "boom" panics inside the host.
    let fault = Arc::new(|r: &Request| {
        if let Request::Apply {
            command: Command::RenamePart { name, .. },
            ..
        } = r
        {
            if name == "boom" {
                panic!("injected fault");
            }
        }
    });
    let dir = tmp("panic");
    let recovery = dir.join("recovery.screwsplit");
    let host = demo_host(HostConfig {
        recovery_file: Some(recovery.clone()),
        fault: Some(fault),
        ..HostConfig::default()
    });
    let mut h = host.handle();
    assert!(matches!(
        run(
            &mut h,
            Request::Apply {
                command: add(arm()),
                merge: None
            }
        ),
        Ok(Outcome::Changed)
    ));
    let good = h.snapshot();
    let good_file = std::fs::read(&recovery).unwrap();
    let r = run(
        &mut h,
        Request::Apply {
            command: rename("1a", "boom"),
            merge: None,
        },
    );
    match r {
        Err(HostError::Panicked { label, message }) => {
            assert_eq!(label, "Rename part to boom");
            assert_eq!(message, "injected fault");
        }
        other => panic!("not a caught panic: {other:?}"),
    }
    let after = h.snapshot();
    // The last good document, the error in the snapshot, the recovery file untouched.
    assert_eq!(after.project, good.project);
    assert!(Arc::ptr_eq(&after.tree, &good.tree));
    assert_eq!(after.undo, good.undo);
    assert!(matches!(after.last_error, Some(HostError::Panicked { .. })));
    assert!(!after.busy());
    assert_eq!(std::fs::read(&recovery).unwrap(), good_file);
    // The next command works, and clears the error.
    assert!(run(
        &mut h,
        Request::Apply {
            command: rename("1a", "arm"),
            merge: None
        }
    )
    .is_ok());
    let s = h.snapshot();
    assert_eq!(s.tree.parts[&"1a".parse::<PartId>().unwrap()].name, "arm");
    assert!(s.last_error.is_none());
    assert_eq!(
        &*s.undo,
        &["Add cut".to_string(), "Rename part to arm".into()]
    );
    let saved = Project::load(&recovery).unwrap();
    assert_eq!(
        &saved, &*s.project,
        "the recovery file follows the document"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Records every snapshot a handle sees, polling from its own thread until `stop`.
fn watch(h: HostHandle, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<Vec<Arc<Snapshot>>> {
    std::thread::spawn(move || {
        let mut seen: Vec<Arc<Snapshot>> = Vec::new();
        loop {
            let s = h.snapshot();
            if seen.last().is_none_or(|l| l.generation != s.generation) {
                seen.push(s);
            }
            if stop.load(Ordering::SeqCst) {
                return seen;
            }
            std::thread::yield_now();
        }
    })
}

#[test]
fn two_front_ends_share_one_document_and_one_history() {
    let host = demo_host(HostConfig::default());
    let (mut a, mut b) = (host.handle(), host.handle());
    let stop = Arc::new(AtomicBool::new(false));
    let watchers = [
        watch(a.clone(), stop.clone()),
        watch(b.clone(), stop.clone()),
    ];
    // Interleaved: A cuts the arm, B the head, A renames, B undoes (A's rename).
    // (An array evaluates in order: the requests are sent in this order.)
    let replies = [
        a.send(Request::Apply {
            command: add(arm()),
            merge: None,
        }),
        b.send(Request::Apply {
            command: add(head()),
            merge: None,
        }),
        a.send(Request::Apply {
            command: rename("1a", "right arm"),
            merge: None,
        }),
        b.send(Request::Undo),
    ];
    let ra: Vec<_> = [replies[0], replies[2]]
        .iter()
        .map(|t| a.wait(*t, WAIT).expect("A's reply"))
        .collect();
    let rb: Vec<_> = [replies[1], replies[3]]
        .iter()
        .map(|t| b.wait(*t, WAIT).expect("B's reply"))
        .collect();
    assert!(ra.iter().chain(&rb).all(|r| r.result.is_ok()));
    // Replies come in the order the requests were sent, whoever sent them.
    let gens = [
        ra[0].generation,
        rb[0].generation,
        ra[1].generation,
        rb[1].generation,
    ];
    assert!(gens.windows(2).all(|w| w[0] < w[1]), "{gens:?}");
    // Each handle only got its own replies.
    assert!(a.poll().is_empty() && b.poll().is_empty());
    // Undo undid the last command, A's rename; redo is there for either.
    let s = a.snapshot();
    assert!(Arc::ptr_eq(&s, &b.snapshot()));
    assert_eq!(&*s.undo, &["Add cut".to_string(), "Add cut".into()]);
    assert_eq!(&*s.redo, &["Rename part to right arm".to_string()]);
    assert_eq!(s.project.cuts.len(), 2);
    assert!(s.project.names.is_empty());
    stop.store(true, Ordering::SeqCst);
    let seen: Vec<Vec<Arc<Snapshot>>> = watchers.into_iter().map(|w| w.join().unwrap()).collect();
    // Both saw generations in increasing order, the same snapshot for the same generation,
    // and the same last one.
    for s in &seen {
        assert!(s.windows(2).all(|w| w[0].generation < w[1].generation));
        assert!(s.windows(2).all(|w| w[0].revision <= w[1].revision));
    }
    for x in &seen[0] {
        if let Some(y) = seen[1].iter().find(|y| y.generation == x.generation) {
            assert!(Arc::ptr_eq(x, y), "generation {} differs", x.generation);
        }
    }
    assert_eq!(
        seen[0].last().map(|s| s.generation),
        seen[1].last().map(|s| s.generation)
    );
    // B's redo brings A's rename back.
    assert!(run(&mut b, Request::Redo).is_ok());
    assert_eq!(a.snapshot().project.names.len(), 1);
}

#[test]
fn cancel_stops_the_running_request_and_changes_nothing() {
    // Hold the request back long enough to cancel it while it runs.
    let started = Arc::new(Mutex::new(None::<Instant>));
    let s2 = started.clone();
    let fault = Arc::new(move |r: &Request| {
        if matches!(r, Request::Apply { .. }) {
            *s2.lock().unwrap() = Some(Instant::now());
            std::thread::sleep(Duration::from_millis(400));
        }
    });
    let host = demo_host(HostConfig {
        recovery_file: None,
        fault: Some(fault),
        ..HostConfig::default()
    });
    let mut h = host.handle();
    let before = h.snapshot();
    let t = h.send(Request::Apply {
        command: add(arm()),
        merge: None,
    });
    let t0 = Instant::now();
    while started.lock().unwrap().is_none() {
        assert!(t0.elapsed() < WAIT);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        h.snapshot().job.is_some(),
        "the snapshot shows the running request"
    );
    h.cancel();
    let r = h.wait(t, WAIT).unwrap();
    assert!(
        matches!(r.result, Err(HostError::Cancelled { .. })),
        "{:?}",
        r.result
    );
    let after = h.snapshot();
    assert_eq!(after.project, before.project);
    assert!(after.job.is_none());
    assert!(after.undo.is_empty());
}

#[test]
fn a_stopped_host_answers_at_once() {
    let host = demo_host(HostConfig::default());
    let mut h = host.handle();
    drop(host);
    let t = h.send(Request::Undo);
    let r = h
        .wait(t, Duration::from_secs(5))
        .expect("an answer, not a hang");
    assert!(matches!(r.result, Err(HostError::Stopped)));
}

#[test]
fn the_editor_is_not_stuck_after_a_panicking_command() {
    use screwsplit_app::editor::doc::Doc;
    use screwsplit_app::editor::files::Files;
    use screwsplit_app::editor::state::Editor;
    let fault = Arc::new(|r: &Request| {
        if matches!(r, Request::Redo) {
            panic!("redo exploded");
        }
    });
    let s = open::open_model(open::DEMO_ARG, None, Default::default()).unwrap();
    let origin = Origin {
        model: open::DEMO_ARG.into(),
        ..Origin::default()
    };
    let doc = Doc::with_config(
        s,
        origin,
        HostConfig {
            recovery_file: None,
            fault: Some(fault),
            ..HostConfig::default()
        },
    );
    let mut ed = Editor::with_doc(doc, Files::default(), None);
    ed.apply(add(arm()));
    assert!(ed.settle(WAIT));
    ed.undo();
    assert!(ed.settle(WAIT));
    let good = ed.snap().project.clone();
    ed.redo();
    assert!(ed.settle(WAIT));
    assert!(!ed.busy(), "the editor is not stuck");
    assert_eq!(ed.snap().project, good, "the project is the last good one");
    let shown: Vec<_> = ed.messages.iter().filter(|m| m.error).collect();
    assert!(
        shown
            .iter()
            .any(|m| m.text.contains("internal error") && m.text.contains("redo exploded")),
        "{shown:?}"
    );
    // The next command works.
    ed.apply(add(head()));
    assert!(ed.settle(WAIT));
    assert_eq!(ed.project().cuts.len(), 1);
    assert_eq!(ed.snap().tree.leaves().len(), 2);
}
