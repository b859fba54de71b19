//! The `screwsplit` binary: parses arguments and hands them to [`screwsplit_app::cli`].

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let code = screwsplit_app::cli::run(&args, &mut std::io::stdout(), &mut std::io::stderr());
    std::process::exit(code);
}
