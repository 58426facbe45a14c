//! SQL functions the catalog needs beyond DataFusion's own.
//!
//! `fisher_p(p)`: Fisher's combination of the non-null p-values of a group (technique (iii)'s
//! per-target false-alarm probability): Q(n, −Σ ln pᵢ), see `kernels::tail`. NULL for none.
//! DuckDB has no such aggregate, so the one catalog question using it is not in the DuckDB
//! comparison.
//!
//! `quantile_cont(x, q)`: the exact linearly interpolated quantile of the non-null values of
//! `x` (position q·(n − 1) between the order statistics — numpy's default and DuckDB's
//! `quantile_cont`, same name and arguments, so the catalog runs unchanged in DuckDB).
//! DataFusion 55's `percentile_cont` truncates the interpolation weight to 10⁻⁶, which moves
//! a χ² threshold by up to 10⁻⁶ of the gap between neighbouring values; thresholds that
//! decide hits should be exact. NULL for no values; `q` must be a constant in [0, 1].

use std::mem::size_of;
use std::sync::Arc;

use datafusion::arrow::array::{Array, ArrayRef, AsArray, Float64Array};
use datafusion::arrow::datatypes::{DataType, Field, FieldRef, Float64Type};
use datafusion::common::utils::SingleRowListArrayBuilder;
use datafusion::common::{DataFusionError, Result, ScalarValue};
use datafusion::logical_expr::function::{AccumulatorArgs, StateFieldsArgs};
use datafusion::logical_expr::{
    Accumulator, AggregateUDF, AggregateUDFImpl, Signature, Volatility,
};

/// Every function of this module, as a session (or a distributed engine's scheduler and
/// executors, which resolve functions by name) registers them.
pub fn functions() -> Vec<AggregateUDF> {
    vec![QuantileCont::udaf(), FisherP::udaf()]
}

/// The `quantile_cont` aggregate.
#[derive(Debug, PartialEq, Eq, Hash)]
pub struct QuantileCont {
    signature: Signature,
}

impl QuantileCont {
    /// The function, ready to register.
    pub fn udaf() -> AggregateUDF {
        AggregateUDF::from(QuantileCont {
            signature: Signature::exact(
                vec![DataType::Float64, DataType::Float64],
                Volatility::Immutable,
            ),
        })
    }
}

impl AggregateUDFImpl for QuantileCont {
    fn name(&self) -> &str {
        "quantile_cont"
    }

    fn signature(&self) -> &Signature {
        &self.signature
    }

    fn return_type(&self, _arg_types: &[DataType]) -> Result<DataType> {
        Ok(DataType::Float64)
    }

    fn accumulator(&self, _acc_args: AccumulatorArgs) -> Result<Box<dyn Accumulator>> {
        Ok(Box::new(QuantileAcc::default()))
    }

    fn state_fields(&self, _args: StateFieldsArgs) -> Result<Vec<FieldRef>> {
        let item = Arc::new(Field::new("item", DataType::Float64, true));
        Ok(vec![
            Arc::new(Field::new("values", DataType::List(item), true)),
            Arc::new(Field::new("q", DataType::Float64, true)),
        ])
    }
}

#[derive(Debug, Default)]
struct QuantileAcc {
    values: Vec<f64>,
    q: Option<f64>,
}

impl QuantileAcc {
    fn set_q(&mut self, a: &ArrayRef) -> Result<()> {
        let qs = a.as_primitive::<Float64Type>();
        for i in 0..qs.len() {
            if qs.is_null(i) {
                continue;
            }
            let q = qs.value(i);
            if !(0.0..=1.0).contains(&q) {
                return Err(DataFusionError::Plan(format!(
                    "quantile_cont: q = {q} is outside [0, 1]"
                )));
            }
            match self.q {
                Some(p) if p != q => {
                    return Err(DataFusionError::Plan(
                        "quantile_cont: q must be a constant".into(),
                    ));
                }
                _ => self.q = Some(q),
            }
        }
        Ok(())
    }
}

impl Accumulator for QuantileAcc {
    fn update_batch(&mut self, values: &[ArrayRef]) -> Result<()> {
        let x = values[0].as_primitive::<Float64Type>();
        self.values
            .extend(x.iter().flatten().filter(|v| !v.is_nan()));
        self.set_q(&values[1])
    }

    fn evaluate(&mut self) -> Result<ScalarValue> {
        let q = self.q.unwrap_or(0.5);
        let v = &mut self.values;
        if v.is_empty() {
            return Ok(ScalarValue::Float64(None));
        }
        // Type 7 by selection, O(n): the value at ⌊h⌋ and the smallest one above it; the
        // same numbers as sorting (kernels::stats::quantile_finite, tested against it).
        let h = q * (v.len() - 1) as f64;
        let lo = h.floor() as usize;
        let (_, a, rest) = v.select_nth_unstable_by(lo, f64::total_cmp);
        let a = *a;
        let b = if h > lo as f64 {
            rest.iter().copied().fold(f64::INFINITY, f64::min)
        } else {
            a
        };
        Ok(ScalarValue::Float64(Some(a + (h - lo as f64) * (b - a))))
    }

    fn size(&self) -> usize {
        size_of::<Self>() + self.values.capacity() * size_of::<f64>()
    }

    fn state(&mut self) -> Result<Vec<ScalarValue>> {
        // One Float64 array wrapped as a single list row: no per-value scalars.
        let values: ArrayRef = Arc::new(Float64Array::from(std::mem::take(&mut self.values)));
        let list = SingleRowListArrayBuilder::new(values).build_list_scalar();
        Ok(vec![list, ScalarValue::Float64(self.q)])
    }

    fn merge_batch(&mut self, states: &[ArrayRef]) -> Result<()> {
        let lists = states[0].as_list::<i32>();
        for i in 0..lists.len() {
            if lists.is_null(i) {
                continue;
            }
            let inner = lists.value(i);
            let f: &Float64Array = inner.as_primitive::<Float64Type>();
            if f.null_count() == 0 {
                self.values.extend_from_slice(f.values());
            } else {
                self.values.extend(f.iter().flatten());
            }
        }
        self.set_q(&states[1])
    }
}

/// The `fisher_p` aggregate.
#[derive(Debug, PartialEq, Eq, Hash)]
pub struct FisherP {
    signature: Signature,
}

impl FisherP {
    /// The function, ready to register.
    pub fn udaf() -> AggregateUDF {
        AggregateUDF::from(FisherP {
            signature: Signature::exact(vec![DataType::Float64], Volatility::Immutable),
        })
    }
}

impl AggregateUDFImpl for FisherP {
    fn name(&self) -> &str {
        "fisher_p"
    }

    fn signature(&self) -> &Signature {
        &self.signature
    }

    fn return_type(&self, _arg_types: &[DataType]) -> Result<DataType> {
        Ok(DataType::Float64)
    }

    fn accumulator(&self, _acc_args: AccumulatorArgs) -> Result<Box<dyn Accumulator>> {
        Ok(Box::new(FisherAcc::default()))
    }

    fn state_fields(&self, _args: StateFieldsArgs) -> Result<Vec<FieldRef>> {
        Ok(vec![
            Arc::new(Field::new("neg_log_sum", DataType::Float64, true)),
            Arc::new(Field::new("n", DataType::Float64, true)),
        ])
    }
}

/// Σ −ln pᵢ and n.
#[derive(Debug, Default)]
struct FisherAcc {
    neg_log_sum: f64,
    n: f64,
}

impl FisherAcc {
    fn add(&mut self, p: f64) {
        if p.is_finite() {
            self.neg_log_sum += -(p.clamp(1e-300, 1.0)).ln();
            self.n += 1.0;
        }
    }
}

impl Accumulator for FisherAcc {
    fn update_batch(&mut self, values: &[ArrayRef]) -> Result<()> {
        for p in values[0].as_primitive::<Float64Type>().iter().flatten() {
            self.add(p);
        }
        Ok(())
    }

    fn evaluate(&mut self) -> Result<ScalarValue> {
        if self.n == 0.0 {
            return Ok(ScalarValue::Float64(None));
        }
        Ok(ScalarValue::Float64(Some(crate::kernels::tail::gamma_q(
            self.n,
            self.neg_log_sum,
        ))))
    }

    fn size(&self) -> usize {
        size_of::<Self>()
    }

    fn state(&mut self) -> Result<Vec<ScalarValue>> {
        Ok(vec![
            ScalarValue::Float64(Some(self.neg_log_sum)),
            ScalarValue::Float64(Some(self.n)),
        ])
    }

    fn merge_batch(&mut self, states: &[ArrayRef]) -> Result<()> {
        let s = states[0].as_primitive::<Float64Type>();
        let n = states[1].as_primitive::<Float64Type>();
        for i in 0..s.len() {
            if !s.is_null(i) && !n.is_null(i) {
                self.neg_log_sum += s.value(i);
                self.n += n.value(i);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::stats::quantile_finite;

    #[test]
    fn fisher_accumulator_matches_the_kernel() {
        let ps = [0.2, 0.01, 0.5, 0.03];
        let mut a = FisherAcc::default();
        let mut b = FisherAcc::default();
        a.add(ps[0]);
        a.add(ps[1]);
        b.add(ps[2]);
        b.add(ps[3]);
        let ScalarValue::Float64(Some(sa)) = a.state().unwrap()[0].clone() else {
            panic!()
        };
        let mut merged = FisherAcc {
            neg_log_sum: sa + b.neg_log_sum,
            n: a.n + b.n,
        };
        let ScalarValue::Float64(Some(got)) = merged.evaluate().unwrap() else {
            panic!()
        };
        let want = crate::kernels::tail::fisher_combined_p(&ps);
        assert!((got - want).abs() < 1e-15, "{got} vs {want}");
    }

    #[test]
    fn selection_equals_the_sorting_reference() {
        let data: Vec<f64> = (0..1001)
            .map(|i| ((i * 7919) % 1009) as f64 * 0.37 - 11.0)
            .collect();
        for q in [0.0, 0.1, 0.5, 0.9, 0.95, 0.99, 1.0] {
            let mut acc = QuantileAcc {
                values: data.clone(),
                q: Some(q),
            };
            let ScalarValue::Float64(Some(got)) = acc.evaluate().unwrap() else {
                panic!()
            };
            assert_eq!(got, quantile_finite(&data, q), "q = {q}");
        }
    }
}
