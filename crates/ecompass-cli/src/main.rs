//! `ecompass-cli`: see `ecompass-cli --help`.

fn main() {
    // Ctrl-C and SIGTERM remove the temporary files being written before the process ends.
    ecompass_cli::signals::install();
    let code = ecompass_cli::run(std::env::args_os());
    std::process::exit(code);
}
