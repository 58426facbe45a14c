//! SQL functions the catalog needs beyond DataFusion's own.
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
use datafusion::common::{DataFusionError, Result, ScalarValue};
use datafusion::logical_expr::function::{AccumulatorArgs, StateFieldsArgs};
use datafusion::logical_expr::{
    Accumulator, AggregateUDF, AggregateUDFImpl, Signature, Volatility,
};

use crate::kernels::stats::quantile_finite;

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
        let v = quantile_finite(&self.values, q);
        Ok(ScalarValue::Float64(
            (!self.values.is_empty() && v.is_finite()).then_some(v),
        ))
    }

    fn size(&self) -> usize {
        size_of::<Self>() + self.values.capacity() * size_of::<f64>()
    }

    fn state(&mut self) -> Result<Vec<ScalarValue>> {
        let list = ScalarValue::List(ScalarValue::new_list_nullable(
            &self
                .values
                .iter()
                .map(|v| ScalarValue::Float64(Some(*v)))
                .collect::<Vec<_>>(),
            &DataType::Float64,
        ));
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
            self.values.extend(f.iter().flatten());
        }
        self.set_q(&states[1])
    }
}
