//! The `screwsplit` binary: with no subcommand it opens the desktop editor (on the embedded
//! demo model, or on the model or project given); with one it runs the command line.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let editor_arg = match args.get(1).map(String::as_str) {
        None => Some(None),
        Some(a) if a.starts_with('-') || screwsplit_app::cli::is_subcommand(a) => None,
        Some(a) => Some(Some(a.to_string())),
    };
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
