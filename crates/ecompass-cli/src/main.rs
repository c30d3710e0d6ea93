//! `ecompass-cli`: see `ecompass-cli --help`.

fn main() {
    let code = ecompass_cli::run(std::env::args_os());
    std::process::exit(code);
}
