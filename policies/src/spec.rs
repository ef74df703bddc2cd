//! [`PolicySpec`]: the one parser of `--policy` arguments, for every command and binding.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::gait::GaitKind;

/// File name of the exported policy inside a run folder.
pub const RUN_POLICY_FILE: &str = "policy.onnx";

/// Which policy to run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PolicySpec {
    /// All-zero actions: position targets at the nominal pose (`zero`).
    Zero,
    /// Uniform actions in [-1, 1] (`random` or `random:SEED`; without a seed, the command's
    /// own seed).
    Random {
        /// The generator's seed, if given.
        seed: Option<u64>,
    },
    /// A scripted gait by name (`shift-and-lift`, `kick-and-swing`).
    Gait(GaitKind),
    /// A learned policy: an ONNX policy file, or a run folder holding `policy.onnx`.
    File(PathBuf),
}

impl PolicySpec {
    /// The named specs, for help texts and errors (a file or run folder is the rest).
    pub fn named() -> Vec<String> {
        let mut names = vec!["zero".to_string(), "random[:SEED]".to_string()];
        names.extend(GaitKind::ALL.iter().map(|g| g.name().to_string()));
        names
    }

    /// The policy file this spec names, if it is a learned one.
    pub fn file(&self) -> Option<&Path> {
        match self {
            PolicySpec::File(p) => Some(p),
            _ => None,
        }
    }

    /// The spec with a default seed filled in for `random`.
    pub fn with_default_seed(self, seed: u64) -> Self {
        match self {
            PolicySpec::Random { seed: None } => PolicySpec::Random { seed: Some(seed) },
            other => other,
        }
    }
}

impl FromStr for PolicySpec {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let bad = |reason: String| Error::Spec {
            spec: s.to_string(),
            reason,
        };
        if s == "zero" {
            return Ok(PolicySpec::Zero);
        }
        if s == "random" {
            return Ok(PolicySpec::Random { seed: None });
        }
        if let Some(seed) = s.strip_prefix("random:") {
            let seed = seed
                .parse()
                .map_err(|_| bad(format!("{seed:?} is not a seed (an unsigned integer)")))?;
            return Ok(PolicySpec::Random { seed: Some(seed) });
        }
        if let Some(kind) = GaitKind::from_name(s) {
            return Ok(PolicySpec::Gait(kind));
        }
        let path = Path::new(s);
        if path.is_dir() {
            let file = path.join(RUN_POLICY_FILE);
            if !file.is_file() {
                return Err(bad(format!(
                    "the folder has no {RUN_POLICY_FILE} (export a run with `python -m tripod_gym export RUN`)"
                )));
            }
            return Ok(PolicySpec::File(file));
        }
        if path.is_file() {
            return Ok(PolicySpec::File(path.to_path_buf()));
        }
        Err(bad(format!(
            "not a policy: one of {}, a policy file (.onnx) or a run folder",
            Self::named().join(", ")
        )))
    }
}

impl fmt::Display for PolicySpec {
    /// The label recordings carry: `zero`, `random:SEED` (`random` without one), the gait's
    /// name, or the policy file's path.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolicySpec::Zero => write!(f, "zero"),
            PolicySpec::Random { seed: Some(s) } => write!(f, "random:{s}"),
            PolicySpec::Random { seed: None } => write!(f, "random"),
            PolicySpec::Gait(kind) => write!(f, "{}", kind.name()),
            PolicySpec::File(p) => write!(f, "{}", p.display()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_back() {
        for s in [
            "zero",
            "random",
            "random:7",
            "shift-and-lift",
            "kick-and-swing",
        ] {
            assert_eq!(s.parse::<PolicySpec>().unwrap().to_string(), s);
        }
        assert_eq!(
            "random".parse::<PolicySpec>().unwrap().with_default_seed(3),
            PolicySpec::Random { seed: Some(3) }
        );
    }

    #[test]
    fn unknown_names_and_empty_run_folders_are_refused() {
        let e = "moonwalk".parse::<PolicySpec>().unwrap_err().to_string();
        assert!(
            e.contains("kick-and-swing") && e.contains("run folder"),
            "{e}"
        );
        assert!("random:x".parse::<PolicySpec>().is_err());
        let dir = std::env::temp_dir().join(format!("tripod-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = dir
            .to_str()
            .unwrap()
            .parse::<PolicySpec>()
            .unwrap_err()
            .to_string();
        assert!(e.contains("policy.onnx"), "{e}");
        std::fs::write(dir.join(RUN_POLICY_FILE), b"x").unwrap();
        assert_eq!(
            dir.to_str().unwrap().parse::<PolicySpec>().unwrap(),
            PolicySpec::File(dir.join(RUN_POLICY_FILE))
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
