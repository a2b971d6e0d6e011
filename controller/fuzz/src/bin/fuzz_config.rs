//! Plain bounded fuzz loop of the `config` target (no nightly needed): `--seconds N`.

fn main() -> std::process::ExitCode {
    footfall_fuzz::driver::main("config", footfall_fuzz::config, &footfall_fuzz::seeds::config())
}
