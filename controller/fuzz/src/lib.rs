//! Fuzz targets: the property of each is "returns, never panics" (an `Err` is a fine answer), and
//! for configurations that parse, that the walking pattern generator they describe can be built
//! and stepped without panicking.

use footfall::experiments::Scenario;
use footfall::settings::WpgSettings;
use footfall::wpg::{InitialState, Wpg};
use footfall_link::{decode_any, Topic};

/// `WpgSettings::from_toml_str`; a configuration that validates is built and stepped twice.
pub fn config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(settings) = WpgSettings::from_toml_str(text) else { return };
    let initial = InitialState::standing(0.0, 0.0, 0.0, settings.robot.feet_distance);
    let Ok(mut wpg) = Wpg::new(settings, initial) else { return };
    let _ = wpg.set_command([0.1, 0.0, 0.0]);
    for _ in 0..2 {
        wpg.step(&[]);
    }
}

/// `Scenario::from_toml_str`, then the look-ups the runner makes.
pub fn scenario(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(s) = Scenario::from_toml_str(text) else { return };
    for k in 0..=8 {
        let t = s.duration * k as f64 / 8.0;
        let _ = (s.command_at(t), s.obstacles_at(t), s.force_at(t));
    }
}

/// `footfall_link::decode_any`: the first byte picks the topic, the rest is the payload.
pub fn link(data: &[u8]) {
    let Some((&first, payload)) = data.split_first() else { return };
    let topic = Topic::ALL[first as usize % Topic::ALL.len()];
    let _ = decode_any(topic, payload);
}

/// Starting inputs of the plain loop (libFuzzer starts from the corpus directory, or nothing).
pub mod seeds {
    pub fn config() -> Vec<Vec<u8>> {
        vec![include_bytes!("../../../config/hrp2.toml").to_vec(), b"[timing]\nhorizon = 24\n".to_vec(), Vec::new()]
    }

    pub fn scenario() -> Vec<Vec<u8>> {
        [
            include_bytes!("../../../config/scenarios/experiment_a.toml").as_slice(),
            include_bytes!("../../../config/scenarios/experiment_b.toml"),
            include_bytes!("../../../config/scenarios/long_sequence.toml"),
            include_bytes!("../../../config/scenarios/start_walk_stop.toml"),
            b"name = \"p\"\nduration = 5.0\n[[push]]\nt = 1.0\nduration = 0.1\nforce = [50.0, 0.0]\n",
        ]
        .iter()
        .map(|s| s.to_vec())
        .collect()
    }

    /// First byte: index into `Topic::ALL` (0 velocity command, 1 goal, 3 obstacle map, 8 clock).
    pub fn link() -> Vec<Vec<u8>> {
        let header = r#""header":{"stamp":1.5,"frame":"world","seq":7}"#;
        [
            (0u8, format!(r#"{{{header},"vx":0.2,"vy":0.0,"wz":0.1}}"#)),
            (1, format!(r#"{{{header},"x":1.0,"y":2.0,"yaw":0.5}}"#)),
            (3, format!(r#"{{{header},"circles":[{{"x":1.0,"y":0.0,"radius":0.2}}],"polygons":[{{"points":[{{"x":0,"y":0}},{{"x":1,"y":0}},{{"x":0,"y":1}}]}}]}}"#)),
            (8, format!(r#"{{{header},"t":3.0}}"#)),
        ]
        .into_iter()
        .map(|(t, s)| [vec![t], s.into_bytes()].concat())
        .collect()
    }
}

/// A bounded random-mutation loop for toolchains without libFuzzer.
pub mod driver {
    use std::panic::{catch_unwind, AssertUnwindSafe};
    use std::process::ExitCode;
    use std::time::{Duration, Instant};

    /// splitmix64.
    pub struct Rng(pub u64);

    impl Rng {
        pub fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        pub fn below(&mut self, n: usize) -> usize {
            (self.next() % n.max(1) as u64) as usize
        }
    }

    /// Tokens worth splicing in: TOML and JSON syntax, numbers at the edges, keys.
    const DICTIONARY: &[&str] = &[
        "nan", "inf", "-inf", "0", "-0", "1e308", "-1e308", "1e-320", "18446744073709551616", "-1", "0.0", "1e9", "[", "]", "{", "}", "=", ",", "\"",
        "\n", "[[push]]", "[[command]]", "[[obstacle]]", "[timing]", "[gains]", "[solver]", "[robot]", "true", "null", "horizon", "samples_per_step",
        "control_period", "sample_period", "velocity", "force", "radius", "duration", "\"header\"", "\"stamp\"", "\"circles\"", "\"points\"",
        "\"seq\"", ":", "1979-05-27T07:32:00Z", "\"\\u0000\"", "'''",
    ];

    /// One random edit of `input`, sometimes splicing from `other`.
    pub fn mutate(rng: &mut Rng, input: &mut Vec<u8>, other: &[u8]) {
        let len = input.len();
        match rng.below(8) {
            0 if len > 0 => {
                let i = rng.below(len);
                input[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(len + 1);
                input.insert(i, rng.next() as u8);
            }
            2 if len > 0 => {
                let i = rng.below(len);
                let n = rng.below((len - i).min(16)) + 1;
                input.drain(i..i + n);
            }
            3 | 4 => {
                let i = rng.below(len + 1);
                let tok = DICTIONARY[rng.below(DICTIONARY.len())].as_bytes();
                input.splice(i..i, tok.iter().copied());
            }
            5 if len > 0 => {
                // Replace a number-like run with a dictionary token.
                let i = rng.below(len);
                let mut j = i;
                while j < len && (input[j].is_ascii_digit() || b".-+eE".contains(&input[j])) {
                    j += 1;
                }
                let tok = DICTIONARY[rng.below(10)].as_bytes();
                input.splice(i..j.max(i + 1).min(len), tok.iter().copied());
            }
            6 if !other.is_empty() => {
                let a = rng.below(other.len());
                let b = (a + rng.below(64) + 1).min(other.len());
                let i = rng.below(len + 1);
                input.splice(i..i, other[a..b].iter().copied());
            }
            _ if len > 1 => {
                let i = rng.below(len);
                let n = rng.below((len - i).min(32)) + 1;
                let chunk: Vec<u8> = input[i..i + n].to_vec();
                input.splice(i..i, chunk);
            }
            _ => input.push(rng.next() as u8),
        }
        input.truncate(1 << 16);
    }

    fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> Result<T, String> {
        match args.iter().position(|a| a == name) {
            None => Ok(default),
            Some(i) => args.get(i + 1).and_then(|v| v.parse().ok()).ok_or(format!("{name} needs a value")),
        }
    }

    /// `--seconds N` (default 10), `--seed S` (default 1); `--input FILE` runs one file (a reproducer).
    /// On a panic the input is written to `crash-<target>-<n>.bin` and the exit code is 1.
    pub fn main(name: &str, target: fn(&[u8]), seeds: &[Vec<u8>]) -> ExitCode {
        let args: Vec<String> = std::env::args().skip(1).collect();
        let parsed = (|| Ok::<_, String>((arg(&args, "--seconds", 10.0f64)?, arg(&args, "--seed", 1u64)?, arg(&args, "--input", String::new())?)))();
        let (seconds, seed, input) = match parsed {
            Ok(p) => p,
            Err(e) => {
                eprintln!("error: {e}\nusage: fuzz_{name} [--seconds N] [--seed S] [--input FILE]");
                return ExitCode::from(2);
            }
        };
        if !input.is_empty() {
            let data = match std::fs::read(&input) {
                Ok(d) => d,
                Err(e) => {
                    eprintln!("error: cannot read {input}: {e}");
                    return ExitCode::from(2);
                }
            };
            target(&data);
            println!("{input}: no panic");
            return ExitCode::SUCCESS;
        }
        std::panic::set_hook(Box::new(|_| {}));
        let mut rng = Rng(seed);
        let mut corpus: Vec<Vec<u8>> = seeds.to_vec();
        if corpus.is_empty() {
            corpus.push(Vec::new());
        }
        let deadline = Instant::now() + Duration::from_secs_f64(seconds.max(0.0));
        let (mut executions, mut crashes) = (0u64, 0u64);
        while Instant::now() < deadline {
            let mut data = corpus[rng.below(corpus.len())].clone();
            let other = corpus[rng.below(corpus.len())].clone();
            for _ in 0..=rng.below(8) {
                mutate(&mut rng, &mut data, &other);
            }
            executions += 1;
            if catch_unwind(AssertUnwindSafe(|| target(&data))).is_err() {
                crashes += 1;
                let path = format!("crash-{name}-{crashes}.bin");
                let _ = std::fs::write(&path, &data);
                eprintln!("panic on input written to {path}: {:?}", String::from_utf8_lossy(&data));
                if crashes >= 10 {
                    break;
                }
            } else if corpus.len() < 4096 && rng.below(16) == 0 {
                // Keep some mutants so that edits accumulate (no coverage feedback here).
                corpus.push(data);
            }
        }
        println!("fuzz_{name}: {executions} executions in {seconds} s, {crashes} crashes, corpus {}", corpus.len());
        if crashes > 0 {
            ExitCode::FAILURE
        } else {
            ExitCode::SUCCESS
        }
    }
}
