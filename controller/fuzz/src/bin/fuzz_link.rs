//! Plain bounded fuzz loop of the `link` target (no nightly needed): `--seconds N`.

fn main() -> std::process::ExitCode {
    footfall_fuzz::driver::main("link", footfall_fuzz::link, &footfall_fuzz::seeds::link())
}
