//! The free parameters a program declares (paper eq. for Φ_g = G_l(Φ_s, I, P_o)): a value of
//! the motion no object property explains — a stroke's lane, where a spiral starts — left to
//! the scene, bounded by the demos' range. The learner writes each as
//!
//! ```text
//! let free_range_<name> = [lo, hi];
//! let <name> = if params.contains("<name>") { params.<name> } else { <default> };
//! ```
//!
//! and the adapter reads them back to choose values for the scene in front of a robot. A line
//! that does not parse, a non-finite bound or an inverted range is no declaration.

/// One declared free parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeParameter {
    pub name: String,
    pub lo: f64,
    pub hi: f64,
    /// The value the program takes without one given, when its binding line says so.
    pub default: Option<f64>,
}

/// The free parameters `source` declares, in order.
pub fn free_parameters(source: &str) -> Vec<FreeParameter> {
    source
        .lines()
        .filter_map(|line| {
            let rest = line.trim().strip_prefix("let free_range_")?;
            let (name, range) = rest.split_once('=')?;
            let range = range.trim().strip_prefix('[')?.strip_suffix("];")?;
            let (lo, hi) = range.split_once(',')?;
            let (lo, hi) = (
                lo.trim().parse::<f64>().ok()?,
                hi.trim().parse::<f64>().ok()?,
            );
            let name = name.trim();
            let ok = !name.is_empty()
                && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                && lo.is_finite()
                && hi.is_finite()
                && lo <= hi;
            ok.then(|| FreeParameter {
                name: name.to_owned(),
                lo,
                hi,
                default: default_of(source, name).filter(|x| (lo..=hi).contains(x)),
            })
        })
        .collect()
}

/// The default in `name`'s binding line (`… else { <default> };`).
fn default_of(source: &str, name: &str) -> Option<f64> {
    let head = format!("let {name} = if params.contains(\"{name}\")");
    let line = source
        .lines()
        .map(str::trim)
        .find(|l| l.starts_with(&head))?;
    let (_, tail) = line.rsplit_once("else {")?;
    let x = tail.trim().strip_suffix("};")?.trim().parse::<f64>().ok()?;
    x.is_finite().then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn declarations_are_read_back_with_their_ranges_and_defaults() {
        let src = "let free_range_lane = [-0.01, 0.06];\n\
                   let lane = if params.contains(\"lane\") { params.lane } else { 0.025 };\n\
                   let free_range_turns = [1.0, 3.0];\n\
                   let x = lane * 2.0;\n";
        let free = free_parameters(src);
        assert_eq!(
            free,
            vec![
                FreeParameter {
                    name: "lane".into(),
                    lo: -0.01,
                    hi: 0.06,
                    default: Some(0.025)
                },
                FreeParameter {
                    name: "turns".into(),
                    lo: 1.0,
                    hi: 3.0,
                    default: None
                },
            ]
        );
    }

    #[test]
    fn malformed_declarations_are_none() {
        assert!(free_parameters("let free_range_a = [2.0, 1.0];\n").is_empty());
        assert!(free_parameters("let free_range_b = [x, 1.0];\n").is_empty());
        assert!(free_parameters("let free_range_c = [NaN, 1.0];\n").is_empty());
        assert!(free_parameters("let free_range_d e = [0.0, 1.0];\n").is_empty());
        // A default outside the range is not taken.
        let src = "let free_range_a = [0.0, 1.0];\n\
                   let a = if params.contains(\"a\") { params.a } else { 5.0 };\n";
        assert_eq!(free_parameters(src)[0].default, None);
    }
}
