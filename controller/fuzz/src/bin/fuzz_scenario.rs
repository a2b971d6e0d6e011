//! Plain bounded fuzz loop of the `scenario` target (no nightly needed): `--seconds N`.

fn main() -> std::process::ExitCode {
    footfall_fuzz::driver::main("scenario", footfall_fuzz::scenario, &footfall_fuzz::seeds::scenario())
}
