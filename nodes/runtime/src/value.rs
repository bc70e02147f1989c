//! A ROS 2 parameter value (rcl_interfaces/ParameterValue): parsed from the command line and
//! params files, converted to and from YAML and the wire type. Shared by [`crate::args`] and
//! [`crate::params`].

use serde_yaml::Value;

/// A ROS 2 parameter value (rcl_interfaces/ParameterValue without byte arrays).
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// Declared without a value (an `Option` field that is `None`); any type may be set.
    NotSet,
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
    BoolArray(Vec<bool>),
    IntegerArray(Vec<i64>),
    DoubleArray(Vec<f64>),
    StringArray(Vec<String>),
}

/// A YAML value that is not a ROS 2 parameter value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValueError {
    #[error("integer {0} does not fit in int64")]
    TooBig(String),
    #[error("arrays must hold one type (bool, integer, double or string)")]
    MixedArray,
    #[error("a parameter value cannot be a mapping")]
    Mapping,
}

impl ParamValue {
    /// A value written on the command line (`-p name:=VALUE`), read as YAML like rcl does.
    pub fn parse_cli(raw: &str) -> std::result::Result<Self, ValueError> {
        if raw.trim().is_empty() {
            return Ok(ParamValue::String(String::new()));
        }
        let v: Value = serde_yaml::from_str(raw).unwrap_or_else(|_| Value::String(raw.to_string()));
        Self::from_yaml(&v)
    }

    /// From a YAML scalar or sequence of one scalar type.
    pub fn from_yaml(v: &Value) -> std::result::Result<Self, ValueError> {
        Ok(match v {
            Value::Null => ParamValue::NotSet,
            Value::Bool(b) => ParamValue::Bool(*b),
            Value::Number(n) if n.is_i64() => ParamValue::Integer(n.as_i64().unwrap_or_default()),
            Value::Number(n) if n.is_u64() => {
                return Err(ValueError::TooBig(n.to_string()));
            }
            Value::Number(n) => ParamValue::Double(n.as_f64().unwrap_or(f64::NAN)),
            Value::String(s) => ParamValue::String(s.clone()),
            Value::Sequence(items) => {
                let scalars: Vec<ParamValue> =
                    items.iter().map(Self::from_yaml).collect::<std::result::Result<_, _>>()?;
                let all = |f: fn(&ParamValue) -> bool| scalars.iter().all(f);
                if scalars.is_empty() {
                    ParamValue::StringArray(vec![])
                } else if all(|s| matches!(s, ParamValue::Bool(_))) {
                    ParamValue::BoolArray(
                        scalars
                            .iter()
                            .filter_map(|s| if let ParamValue::Bool(b) = s { Some(*b) } else { None })
                            .collect(),
                    )
                } else if all(|s| matches!(s, ParamValue::Integer(_))) {
                    ParamValue::IntegerArray(
                        scalars
                            .iter()
                            .filter_map(|s| if let ParamValue::Integer(i) = s { Some(*i) } else { None })
                            .collect(),
                    )
                } else if all(|s| matches!(s, ParamValue::Integer(_) | ParamValue::Double(_))) {
                    ParamValue::DoubleArray(
                        scalars
                            .iter()
                            .filter_map(|s| match s {
                                ParamValue::Integer(i) => Some(*i as f64),
                                ParamValue::Double(d) => Some(*d),
                                _ => None,
                            })
                            .collect(),
                    )
                } else if all(|s| matches!(s, ParamValue::String(_))) {
                    ParamValue::StringArray(
                        scalars
                            .iter()
                            .filter_map(|s| if let ParamValue::String(x) = s { Some(x.clone()) } else { None })
                            .collect(),
                    )
                } else {
                    return Err(ValueError::MixedArray);
                }
            }
            Value::Mapping(_) => return Err(ValueError::Mapping),
            Value::Tagged(t) => return Self::from_yaml(&t.value),
        })
    }

    pub fn to_yaml(&self) -> Value {
        match self {
            ParamValue::NotSet => Value::Null,
            ParamValue::Bool(b) => Value::Bool(*b),
            ParamValue::Integer(i) => Value::Number((*i).into()),
            ParamValue::Double(d) => Value::Number((*d).into()),
            ParamValue::String(s) => Value::String(s.clone()),
            ParamValue::BoolArray(v) => Value::Sequence(v.iter().map(|b| Value::Bool(*b)).collect()),
            ParamValue::IntegerArray(v) => Value::Sequence(v.iter().map(|i| Value::Number((*i).into())).collect()),
            ParamValue::DoubleArray(v) => Value::Sequence(v.iter().map(|d| Value::Number((*d).into())).collect()),
            ParamValue::StringArray(v) => Value::Sequence(v.iter().map(|s| Value::String(s.clone())).collect()),
        }
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::NotSet => "not set",
            ParamValue::Bool(_) => "bool",
            ParamValue::Integer(_) => "integer",
            ParamValue::Double(_) => "double",
            ParamValue::String(_) => "string",
            ParamValue::BoolArray(_) => "bool array",
            ParamValue::IntegerArray(_) => "integer array",
            ParamValue::DoubleArray(_) => "double array",
            ParamValue::StringArray(_) => "string array",
        }
    }

    /// `self` converted to the type of `declared`, if ROS would accept it there.
    pub fn coerce_to(&self, declared: &ParamValue) -> Option<ParamValue> {
        use ParamValue::*;
        let empty_array = |v: &ParamValue| match v {
            StringArray(a) => a.is_empty(),
            _ => false,
        };
        Some(match (declared, self) {
            (NotSet, v) => v.clone(),
            (Double(_), Integer(i)) => Double(*i as f64),
            (DoubleArray(_), IntegerArray(a)) => DoubleArray(a.iter().map(|i| *i as f64).collect()),
            (BoolArray(_), v) if empty_array(v) => BoolArray(vec![]),
            (IntegerArray(_), v) if empty_array(v) => IntegerArray(vec![]),
            (DoubleArray(_), v) if empty_array(v) => DoubleArray(vec![]),
            // An empty default array has no element type yet: any array fits it.
            (d, v @ (BoolArray(_) | IntegerArray(_) | DoubleArray(_))) if empty_array(d) => v.clone(),
            (d, v) if std::mem::discriminant(d) == std::mem::discriminant(v) => v.clone(),
            _ => return None,
        })
    }

    pub fn to_ros2(&self) -> ros2_client::ParameterValue {
        use ros2_client::ParameterValue as P;
        match self.clone() {
            ParamValue::NotSet => P::NotSet,
            ParamValue::Bool(b) => P::Boolean(b),
            ParamValue::Integer(i) => P::Integer(i),
            ParamValue::Double(d) => P::Double(d),
            ParamValue::String(s) => P::String(s),
            ParamValue::BoolArray(v) => P::BooleanArray(v),
            ParamValue::IntegerArray(v) => P::IntegerArray(v),
            ParamValue::DoubleArray(v) => P::DoubleArray(v),
            ParamValue::StringArray(v) => P::StringArray(v),
        }
    }

    pub fn from_ros2(v: &ros2_client::ParameterValue) -> Self {
        use ros2_client::ParameterValue as P;
        match v.clone() {
            P::NotSet | P::ByteArray(_) => ParamValue::NotSet,
            P::Boolean(b) => ParamValue::Bool(b),
            P::Integer(i) => ParamValue::Integer(i),
            P::Double(d) => ParamValue::Double(d),
            P::String(s) => ParamValue::String(s),
            P::BooleanArray(v) => ParamValue::BoolArray(v),
            P::IntegerArray(v) => ParamValue::IntegerArray(v),
            P::DoubleArray(v) => ParamValue::DoubleArray(v),
            P::StringArray(v) => ParamValue::StringArray(v),
        }
    }
}
