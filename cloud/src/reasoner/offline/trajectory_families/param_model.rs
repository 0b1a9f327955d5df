//! f_p: a trajectory parameter as a function of the object properties. Candidates are a
//! constant and a proportion of one bounding-box feature of the master or slave object;
//! with demos whose objects differ, leave-one-out error picks the model (a proportion has to
//! beat the constant clearly), otherwise the constant stands — one demo, or demos on the same
//! objects, cannot tell how a parameter scales.

use fmimic_shared::model::ObjectProperties;

use super::num;

/// A bounding-box feature a parameter may scale with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    MasterSize(usize),
    SlaveSize(usize),
    /// min(master x, master y): the footprint's short side (a pie's radius).
    MasterFootprint,
}

impl Feature {
    pub const ALL: [Feature; 7] = [
        Feature::MasterSize(0),
        Feature::MasterSize(1),
        Feature::MasterSize(2),
        Feature::SlaveSize(0),
        Feature::SlaveSize(1),
        Feature::SlaveSize(2),
        Feature::MasterFootprint,
    ];

    pub fn value(self, master: &ObjectProperties, slave: &ObjectProperties) -> f64 {
        match self {
            Feature::MasterSize(k) => master.bbox_size_m[k],
            Feature::SlaveSize(k) => slave.bbox_size_m[k],
            Feature::MasterFootprint => master.bbox_size_m[0].min(master.bbox_size_m[1]),
        }
    }

    /// The feature as a program expression over the `master` / `slave` inputs.
    pub fn expr(self) -> String {
        match self {
            Feature::MasterSize(k) => format!("master.size[{k}]"),
            Feature::SlaveSize(k) => format!("slave.size[{k}]"),
            Feature::MasterFootprint => "min(master.size[0], master.size[1])".into(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamModel {
    Constant(f64),
    Proportional { k: f64, feature: Feature },
}

impl ParamModel {
    /// Chooses the model of a parameter that took `values[i]` on the objects of demo `i`.
    pub fn choose(values: &[f64], objects: &[(&ObjectProperties, &ObjectProperties)]) -> Self {
        let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
        if values.len() < 2 {
            return ParamModel::Constant(mean);
        }
        let loo = |predict: &dyn Fn(usize) -> f64| -> f64 {
            (0..values.len())
                .map(|i| (predict(i) - values[i]).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let n = values.len() as f64;
        let constant_error = loo(&|i| (mean * n - values[i]) / (n - 1.0));
        let mut best: Option<(f64, ParamModel)> = None;
        for feature in Feature::ALL {
            let f: Vec<f64> = objects.iter().map(|(m, s)| feature.value(m, s)).collect();
            let f_mean = f.iter().sum::<f64>() / n;
            let spread = (f.iter().map(|x| (x - f_mean).powi(2)).sum::<f64>() / n).sqrt();
            if f_mean <= 1e-6 || spread / f_mean < 0.05 {
                continue;
            }
            // Least-squares k through the origin, left out one at a time.
            let k_without = |i: usize| {
                let (num, den) = (0..values.len())
                    .filter(|&j| j != i)
                    .fold((0.0, 0.0), |(a, b), j| {
                        (a + values[j] * f[j], b + f[j] * f[j])
                    });
                if den > 0.0 { num / den } else { 0.0 }
            };
            let error = loo(&|i| k_without(i) * f[i]);
            if best.is_none_or(|(e, _)| error < e) {
                let (num, den) = (0..values.len()).fold((0.0, 0.0), |(a, b), j| {
                    (a + values[j] * f[j], b + f[j] * f[j])
                });
                best = Some((
                    error,
                    ParamModel::Proportional {
                        k: num / den,
                        feature,
                    },
                ));
            }
        }
        match best {
            Some((error, model)) if error < 0.7 * constant_error => model,
            _ => ParamModel::Constant(mean),
        }
    }

    pub fn value(&self, master: &ObjectProperties, slave: &ObjectProperties) -> f64 {
        match *self {
            ParamModel::Constant(c) => c,
            ParamModel::Proportional { k, feature } => k * feature.value(master, slave),
        }
    }

    pub fn expr(&self) -> String {
        match *self {
            ParamModel::Constant(c) => num(c),
            ParamModel::Proportional { k, feature } => format!("({} * {})", num(k), feature.expr()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::props;
    use super::*;

    #[test]
    fn a_parameter_that_follows_the_master_size_is_proportional() {
        let masters = [
            props("pie", [0.2, 0.2, 0.02]),
            props("pie", [0.3, 0.3, 0.02]),
            props("pie", [0.16, 0.16, 0.02]),
        ];
        let slave = props("spoon", [0.15, 0.02, 0.02]);
        let objects: Vec<_> = masters.iter().map(|m| (m, &slave)).collect();
        let values: Vec<f64> = masters.iter().map(|m| 0.4 * m.bbox_size_m[0]).collect();
        match ParamModel::choose(&values, &objects) {
            ParamModel::Proportional { k, feature } => {
                assert!((k - 0.4).abs() < 1e-9);
                assert!(matches!(
                    feature,
                    Feature::MasterSize(0) | Feature::MasterSize(1) | Feature::MasterFootprint
                ));
            }
            other => panic!("expected proportional, got {other:?}"),
        }
        // Same objects every time: nothing to scale with.
        let same: Vec<_> = (0..3).map(|_| (&masters[0], &slave)).collect();
        assert!(matches!(
            ParamModel::choose(&[0.1, 0.11, 0.09], &same),
            ParamModel::Constant(_)
        ));
    }
}
