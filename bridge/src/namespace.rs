//! Robot namespaces of recorded keys: `footfall/<robot>/<suffix>`.

use footfall_link::KEY_PREFIX;

/// The robot chunk and the rest of `footfall/<robot>/<suffix>`; `None` for keys outside it.
pub fn split_robot(key: &str) -> Option<(&str, &str)> {
    let rest = key.strip_prefix(KEY_PREFIX)?.strip_prefix('/')?;
    let (robot, suffix) = rest.split_once('/')?;
    (!robot.is_empty() && !suffix.is_empty()).then_some((robot, suffix))
}

/// `footfall/<robot>/<suffix>` moved to `footfall/<to>/<suffix>`; other keys unchanged.
pub fn remap(key: &str, to: Option<&str>) -> String {
    match (to, split_robot(key)) {
        (Some(to), Some((_, suffix))) => format!("{KEY_PREFIX}/{to}/{suffix}"),
        _ => key.to_string(),
    }
}

/// Why a robot name cannot be a namespace.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid robot name {0:?}: it must be one non-empty key chunk without '/', '*', '$', '?' or '#'")]
pub struct InvalidRobot(pub String);

/// Checks that `robot` is one concrete key chunk.
pub fn check_robot(robot: &str) -> Result<(), InvalidRobot> {
    if robot.is_empty() || robot.contains(['/', '*', '$', '?', '#']) {
        Err(InvalidRobot(robot.to_string()))
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remaps_only_robot_namespaced_keys() {
        assert_eq!(remap("footfall/hrp2/cmd/velocity", Some("sim")), "footfall/sim/cmd/velocity");
        assert_eq!(remap("footfall/hrp2/debug/raw", Some("sim")), "footfall/sim/debug/raw");
        assert_eq!(remap("footfall/hrp2/clock", None), "footfall/hrp2/clock");
        assert_eq!(remap("footfall/hrp2", Some("sim")), "footfall/hrp2");
        assert_eq!(remap("footfall//clock", Some("sim")), "footfall//clock");
        assert_eq!(remap("other/hrp2/clock", Some("sim")), "other/hrp2/clock");
        assert_eq!(remap("footfallx/hrp2/clock", Some("sim")), "footfallx/hrp2/clock");
    }

    #[test]
    fn robot_names_are_one_chunk() {
        assert!(check_robot("sim2").is_ok());
        for bad in ["", "a/b", "*", "a$", "a?", "#"] {
            assert!(check_robot(bad).is_err(), "{bad:?}");
        }
    }
}
