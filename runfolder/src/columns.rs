//! The columns of `trajectory.csv`: the key `tick, t, vehicle`, the plant model's base
//! columns ([`ModelKind::base_columns`]), the optional `lost` column, then the law's extra
//! columns. The writer builds its header with [`Columns::header_line`]; readers check a
//! header and learn its parts with [`Columns::parse`].

use thiserror::Error;

/// The first three columns of every row: the tick, its time `t = tick * dt`, and the
/// vehicle (0 is the virtual leader, followers are `1..=m`).
pub const KEY_COLUMNS: [&str; 3] = ["tick", "t", "vehicle"];

/// The column (0/1) a scenario whose fault plan can disable vehicles gets right after
/// the base columns: 1 where the vehicle was not alive at that tick.
pub const LOST: &str = "lost";

/// What is wrong with a `trajectory.csv` (or `events.csv`) header.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum HeaderError {
    #[error("the header must start with {}, found {found:?}", .expected.join(","))]
    Key {
        expected: &'static [&'static str],
        found: String,
    },
    #[error("the header names neither x,y,theta (a vehicle) nor state (a scalar agent)")]
    UnknownModel,
    #[error("a {model} header lacks the column(s) {}", .missing.join(", "))]
    Missing {
        model: &'static str,
        missing: Vec<&'static str>,
    },
    #[error(
        "column {position} of a {model} header is {found:?} where {expected:?} belongs \
         (the {model} columns after tick,t,vehicle are {order})"
    )]
    Misplaced {
        model: &'static str,
        /// 1-based, counting `tick` as column 1.
        position: usize,
        expected: &'static str,
        found: String,
        order: String,
    },
    #[error("the header has the column {name:?} twice")]
    Duplicate { name: String },
}

/// The plant model of a run, as far as `trajectory.csv` is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModelKind {
    SingleIntegrator,
    DoubleIntegrator,
    Unicycle,
    DynamicUnicycle,
    /// Car-like (4.2): the pose, the steering angle `phi` and the `(v, w)` command.
    CarLike,
}

impl ModelKind {
    pub const ALL: [ModelKind; 5] = [
        ModelKind::SingleIntegrator,
        ModelKind::DoubleIntegrator,
        ModelKind::Unicycle,
        ModelKind::DynamicUnicycle,
        ModelKind::CarLike,
    ];

    /// The columns every row of this model has, after `tick, t, vehicle`, in file order.
    /// The one list of them: the writer's header and the readers' checks both come
    /// from here.
    pub fn base_columns(self) -> &'static [&'static str] {
        match self {
            ModelKind::SingleIntegrator => {
                &["state", "u", "reference", "position_error", "heading_error"]
            }
            ModelKind::DoubleIntegrator => &[
                "state",
                "d",
                "u",
                "reference",
                "d_ref",
                "position_error",
                "heading_error",
            ],
            ModelKind::Unicycle => &[
                "x",
                "y",
                "theta",
                "v",
                "w",
                "x_ref",
                "y_ref",
                "theta_ref",
                "position_error",
                "heading_error",
            ],
            ModelKind::CarLike => &[
                "x",
                "y",
                "theta",
                "phi",
                "v",
                "w",
                "x_ref",
                "y_ref",
                "theta_ref",
                "position_error",
                "heading_error",
            ],
            ModelKind::DynamicUnicycle => &[
                "x",
                "y",
                "theta",
                "v",
                "w",
                "tau1",
                "tau2",
                "x_ref",
                "y_ref",
                "theta_ref",
                "position_error",
                "heading_error",
            ],
        }
    }

    /// Scalar agents (thesis Ch. 3) rather than vehicles in the plane.
    pub fn is_scalar(self) -> bool {
        matches!(
            self,
            ModelKind::SingleIntegrator | ModelKind::DoubleIntegrator
        )
    }

    /// A name for messages and titles, e.g. `dynamic unicycle`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::SingleIntegrator => "single integrator",
            ModelKind::DoubleIntegrator => "double integrator",
            ModelKind::Unicycle => "unicycle",
            ModelKind::DynamicUnicycle => "dynamic unicycle",
            ModelKind::CarLike => "car-like vehicle",
        }
    }

    /// Tells the model from the names of a header (the whole header or the columns
    /// after `tick, t, vehicle`: the key columns do not matter here). Every base column
    /// of the model must be present; where they stand is [`Columns::parse`]'s business.
    pub fn from_columns<S: AsRef<str>>(columns: &[S]) -> Result<ModelKind, HeaderError> {
        let has = |name: &str| columns.iter().any(|c| c.as_ref() == name);
        // The columns that only one model has decide; the rest is checked below.
        let kind = if has("x") && has("y") && has("theta") {
            if has("tau1") || has("tau2") {
                ModelKind::DynamicUnicycle
            } else if has("phi") {
                ModelKind::CarLike
            } else {
                ModelKind::Unicycle
            }
        } else if has("state") {
            if has("d") {
                ModelKind::DoubleIntegrator
            } else {
                ModelKind::SingleIntegrator
            }
        } else {
            return Err(HeaderError::UnknownModel);
        };
        let missing: Vec<&'static str> = kind
            .base_columns()
            .iter()
            .copied()
            .filter(|c| !has(c))
            .collect();
        if !missing.is_empty() {
            return Err(HeaderError::Missing {
                model: kind.name(),
                missing,
            });
        }
        Ok(kind)
    }
}

/// A whole `trajectory.csv` header: [`KEY_COLUMNS`], the model's base columns, the
/// [`LOST`] column if the run can lose vehicles, then the law's extra columns
/// (estimator and filter states), in that order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Columns {
    pub model: ModelKind,
    /// Whether the [`LOST`] column is there.
    pub lost: bool,
    /// The law's extra columns, in file order.
    pub extras: Vec<String>,
}

impl Columns {
    pub fn new(model: ModelKind, lost: bool, extras: Vec<String>) -> Columns {
        Columns {
            model,
            lost,
            extras,
        }
    }

    /// The columns after `tick, t, vehicle`, in file order.
    pub fn data_columns(&self) -> impl Iterator<Item = &str> {
        self.model
            .base_columns()
            .iter()
            .copied()
            .chain(self.lost.then_some(LOST))
            .chain(self.extras.iter().map(String::as_str))
    }

    /// Every column, `tick` first.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        KEY_COLUMNS.iter().copied().chain(self.data_columns())
    }

    /// The number of fields of every row.
    pub fn field_count(&self) -> usize {
        KEY_COLUMNS.len()
            + self.model.base_columns().len()
            + usize::from(self.lost)
            + self.extras.len()
    }

    /// The header as written, comma-separated, without the line end.
    pub fn header_line(&self) -> String {
        let mut line = String::with_capacity(16 * self.field_count());
        for (i, name) in self.names().enumerate() {
            if i > 0 {
                line.push(',');
            }
            line.push_str(name);
        }
        line
    }

    /// Reads a header (its fields, already split and trimmed). The key columns must come
    /// first and the base columns of the model next, in [`ModelKind::base_columns`]
    /// order; a `lost` right after them is the [`LOST`] column, and anything after that
    /// is an extra column. The error names the first column that is wrong.
    pub fn parse<S: AsRef<str>>(header: &[S]) -> Result<Columns, HeaderError> {
        let names: Vec<&str> = header.iter().map(AsRef::as_ref).collect();
        if names.len() <= KEY_COLUMNS.len() || names[..KEY_COLUMNS.len()] != KEY_COLUMNS {
            return Err(HeaderError::Key {
                expected: &KEY_COLUMNS,
                found: names.join(","),
            });
        }
        let data = &names[KEY_COLUMNS.len()..];
        let model = ModelKind::from_columns(data)?;
        let base = model.base_columns();
        for (i, &want) in base.iter().enumerate() {
            // All base columns are present (from_columns checked), so `data` is at least
            // as long as `base`; `get` keeps this safe regardless.
            let found = data.get(i).copied().unwrap_or("");
            if found != want {
                return Err(HeaderError::Misplaced {
                    model: model.name(),
                    position: KEY_COLUMNS.len() + i + 1,
                    expected: want,
                    found: found.to_string(),
                    order: base.join(","),
                });
            }
        }
        let rest = &data[base.len()..];
        let lost = rest.first() == Some(&LOST);
        let extras: Vec<String> = rest[usize::from(lost)..]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let mut seen: Vec<&str> = Vec::with_capacity(names.len());
        for &name in &names {
            if seen.contains(&name) {
                return Err(HeaderError::Duplicate {
                    name: name.to_string(),
                });
            }
            seen.push(name);
        }
        Ok(Columns {
            model,
            lost,
            extras,
        })
    }

    /// [`Columns::parse`] of one header line (a line end and blanks around the names are
    /// ignored). Names are not quoted in `trajectory.csv`, so a plain split suffices.
    pub fn parse_line(line: &str) -> Result<Columns, HeaderError> {
        let fields: Vec<&str> = line
            .trim_end_matches(['\n', '\r'])
            .split(',')
            .map(str::trim)
            .collect();
        Columns::parse(&fields)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn extras_cases() -> Vec<Vec<String>> {
        vec![
            vec![],
            vec!["zeta1".to_string()],
            vec!["m_hat".to_string(), "I_hat".to_string(), "z2".to_string()],
        ]
    }

    #[test]
    fn headers_round_trip_for_every_kind_with_and_without_lost_and_extras() {
        for model in ModelKind::ALL {
            for lost in [false, true] {
                for extras in extras_cases() {
                    let columns = Columns::new(model, lost, extras.clone());
                    let line = columns.header_line();
                    assert_eq!(line.split(',').count(), columns.field_count(), "{line}");
                    assert_eq!(Columns::parse_line(&line).as_ref(), Ok(&columns), "{line}");
                    assert_eq!(
                        Columns::parse_line(&format!("{line}\r\n")).as_ref(),
                        Ok(&columns)
                    );
                    assert_eq!(
                        ModelKind::from_columns(&line.split(',').collect::<Vec<_>>()),
                        Ok(model)
                    );
                }
            }
        }
    }

    #[test]
    fn header_lines_are_the_bytes_the_writer_has_always_written() {
        let dynamic = Columns::new(ModelKind::DynamicUnicycle, true, vec!["m_hat".into()]);
        assert_eq!(
            dynamic.header_line(),
            "tick,t,vehicle,x,y,theta,v,w,tau1,tau2,x_ref,y_ref,theta_ref,position_error,\
             heading_error,lost,m_hat"
        );
        let single = Columns::new(ModelKind::SingleIntegrator, false, vec![]);
        assert_eq!(
            single.header_line(),
            "tick,t,vehicle,state,u,reference,position_error,heading_error"
        );
    }

    #[test]
    fn models_are_told_by_the_header() {
        let cols = |s: &str| s.split(',').map(str::to_string).collect::<Vec<_>>();
        let uni = "x,y,theta,v,w,x_ref,y_ref,theta_ref,position_error,heading_error,d1";
        assert_eq!(ModelKind::from_columns(&cols(uni)), Ok(ModelKind::Unicycle));
        let di = "state,d,u,reference,d_ref,position_error,heading_error";
        assert_eq!(
            ModelKind::from_columns(&cols(di)),
            Ok(ModelKind::DoubleIntegrator)
        );
        let err = ModelKind::from_columns(&cols("x,y,theta,v")).unwrap_err();
        assert!(err.to_string().contains("x_ref"), "{err}");
        let err = ModelKind::from_columns(&cols("foo")).unwrap_err();
        assert_eq!(err, HeaderError::UnknownModel);
        assert!(err.to_string().contains("header"), "{err}");
    }

    #[test]
    fn parse_errors_name_what_is_wrong() {
        let err =
            Columns::parse_line("t,tick,vehicle,state,u,reference,position_error,heading_error")
                .unwrap_err()
                .to_string();
        assert!(err.contains("tick,t,vehicle"), "{err}");
        assert!(Columns::parse_line("tick,t,vehicle").is_err());

        // Swapped base columns: the first wrong one is named with its position.
        let err =
            Columns::parse_line("tick,t,vehicle,u,state,reference,position_error,heading_error")
                .unwrap_err();
        match &err {
            HeaderError::Misplaced {
                position,
                expected,
                found,
                ..
            } => {
                assert_eq!((*position, *expected, found.as_str()), (4, "state", "u"));
            }
            other => panic!("{other:?}"),
        }
        assert!(err.to_string().contains("single integrator"), "{err}");

        // `lost` anywhere but right after the base columns is an extra: twice is an error.
        let err = Columns::parse_line(
            "tick,t,vehicle,state,u,reference,position_error,heading_error,lost,z,z",
        )
        .unwrap_err();
        assert_eq!(err, HeaderError::Duplicate { name: "z".into() });
    }
}
