//! The `screwsplit` binary: with no subcommand it opens the desktop editor (on the embedded
//! demo model, or on the model or project given); with one it runs the command line.

/// Big blocks on huge pages: fewer page faults loading and checking big models.
#[global_allocator]
static ALLOC: screwsplit_app::alloc::HugePages = screwsplit_app::alloc::HugePages;

fn main() {
    let mut args: Vec<String> = std::env::args().collect();
    // `screwsplit --vr [MODEL | PROJECT]`: the editor, entering VR at once.
    if args.get(1).map(String::as_str) == Some("--vr") {
        args.remove(1);
        if let Err(e) = screwsplit_app::editor::run_with_vr(args.get(1).cloned(), false, true) {
            eprintln!("screwsplit: {e:#}");
            std::process::exit(1);
        }
        return;
    }
    let editor_arg = match args.get(1).map(String::as_str) {
        None => Some(None),
        Some(a) if a.starts_with('-') || screwsplit_app::cli::is_subcommand(a) => None,
        Some(a) => Some(Some(a.to_string())),
    };
    if let Some(why) = editor_arg
        .as_ref()
        .and_then(|a| a.as_deref())
        .and_then(screwsplit_app::cli::unknown_word)
    {
        eprintln!("screwsplit: {why}");
        std::process::exit(2);
    }
    if let Some(model) = editor_arg {
        if let Err(e) = screwsplit_app::editor::run(model) {
            eprintln!("screwsplit: {e:#}");
            std::process::exit(1);
        }
        return;
    }
    let code = screwsplit_app::cli::run(&args, &mut std::io::stdout(), &mut std::io::stderr());
    std::process::exit(code);
}
