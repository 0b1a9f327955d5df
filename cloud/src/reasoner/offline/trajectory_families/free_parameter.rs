//! Free program parameters (paper eq. for Φ_g = G_l(Φ_s, I, P_o)): a parameter of the motion
//! that no object property explains and the demos do not agree on — where a spiral starts and
//! how many turns it makes — stays free in the program, bounded by the demos' range, like the
//! placement offset ([`super::free_offset`]). The program declares it as
//! `let free_range_<name> = [lo, hi];` and reads `params.<name>` (default: the family's
//! choice); the learner checks each demo with the value in the range that reproduces it best.

use super::num;

/// Declares the free parameter `name` in `[lo, hi]` and binds it (the given value, else
/// `default`).
pub fn declare(name: &str, lo: f64, hi: f64, default: f64) -> String {
    format!(
        "let free_range_{name} = [{lo}, {hi}];\n\
         let {name} = if params.contains(\"{name}\") {{ params.{name} }} else {{ {default} }};\n",
        lo = num(lo),
        hi = num(hi),
        default = num(default),
    )
}

/// The free parameters a program declares: `(name, lo, hi)`, in order (the reader is
/// `fmimic_shared::program::free_parameters`, which the adapter uses too).
pub fn declared(source: &str) -> Vec<(String, f64, f64)> {
    fmimic_shared::program::free_parameters(source)
        .into_iter()
        .map(|p| (p.name, p.lo, p.hi))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_declared_parameter_is_read_back_with_its_range() {
        let src = format!(
            "{}{}let x = sweep * 2.0;\n",
            declare("sweep", 21.0, 31.5, 26.0),
            declare("theta0", -1.0, 5.0, 2.0)
        );
        assert_eq!(
            declared(&src),
            vec![("sweep".into(), 21.0, 31.5), ("theta0".into(), -1.0, 5.0)]
        );
        // A malformed or inverted declaration is no declaration.
        assert!(
            declared("let free_range_a = [2.0, 1.0];\nlet free_range_b = [x, 1.0];\n").is_empty()
        );
    }
}
