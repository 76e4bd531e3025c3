//! Parameter widgets drawn from the node specifications (range, unit, description, live),
//! shared by the nodes' inline rows and the inspector.

use crate::graph::{ParamKind, ParamSpec, ParamValue};
use eframe::egui;

/// The tooltip of a parameter: description, unit, range, and whether it changes live.
pub fn tooltip(spec: &ParamSpec) -> String {
    let range = match &spec.kind {
        ParamKind::Float { min, max } | ParamKind::Vec3 { min, max } => {
            format!("range [{min}, {max}]")
        }
        ParamKind::Int { min, max } | ParamKind::Int3 { min, max } => {
            format!("range [{min}, {max}]")
        }
        ParamKind::Choice(c) => format!("one of {}", c.join(", ")),
        ParamKind::Bool | ParamKind::Text => String::new(),
    };
    let unit = if spec.unit.is_empty() {
        String::new()
    } else {
        format!("unit {}  ", spec.unit)
    };
    format!(
        "{}\n{unit}{range}\n{}",
        spec.description,
        if spec.live {
            "live: applies at the next frame"
        } else {
            "changing it resets the simulation"
        }
    )
}

fn speed(min: f64, max: f64, v: f64) -> f64 {
    // a pixel of drag moves a hundredth of the value's magnitude (or of the range)
    let span = if (max - min).is_finite() {
        max - min
    } else {
        1.0
    };
    (v.abs() * 0.01).max(span.min(10.0) * 1e-4).max(1e-6)
}

/// Draws the widget of one parameter; returns the new value when the user changed it.
/// `continuous` is set while the change is part of a drag (one undo step).
pub fn widget(
    ui: &mut egui::Ui,
    spec: &ParamSpec,
    value: &ParamValue,
    id: egui::Id,
) -> Option<(ParamValue, bool)> {
    let label = if spec.unit.is_empty() {
        spec.name.to_string()
    } else {
        format!("{} ({})", spec.name, spec.unit)
    };
    let tip = tooltip(spec);
    let mut out = None;
    ui.horizontal(|ui| {
        // the value widgets are labelled by the parameter's name (screen readers, tests)
        let name = ui.label(&label).on_hover_text(&tip).id;
        match (&spec.kind, value) {
            (ParamKind::Float { min, max }, ParamValue::Float(v)) => {
                let mut x = *v;
                let r = ui
                    .add(
                        egui::DragValue::new(&mut x)
                            .range(*min..=*max)
                            .speed(speed(*min, *max, *v))
                            .max_decimals(6),
                    )
                    .labelled_by(name)
                    .on_hover_text(&tip);
                if x != *v {
                    out = Some((ParamValue::Float(x), r.dragged()));
                }
            }
            (ParamKind::Int { min, max }, ParamValue::Int(v)) => {
                let mut x = *v;
                let r = ui
                    .add(egui::DragValue::new(&mut x).range(*min..=*max))
                    .labelled_by(name)
                    .on_hover_text(&tip);
                if x != *v {
                    out = Some((ParamValue::Int(x), r.dragged()));
                }
            }
            (ParamKind::Bool, ParamValue::Bool(v)) => {
                let mut x = *v;
                ui.checkbox(&mut x, "")
                    .labelled_by(name)
                    .on_hover_text(&tip);
                if x != *v {
                    out = Some((ParamValue::Bool(x), false));
                }
            }
            (ParamKind::Vec3 { min, max }, ParamValue::Vec3(v)) => {
                let mut x = *v;
                let mut dragged = false;
                for c in &mut x {
                    let sp = speed(*min, *max, *c);
                    let r = ui.add(
                        egui::DragValue::new(c)
                            .range(*min..=*max)
                            .speed(sp)
                            .max_decimals(5),
                    );
                    dragged |= r.labelled_by(name).dragged();
                }
                if x != *v {
                    out = Some((ParamValue::Vec3(x), dragged));
                }
            }
            (ParamKind::Int3 { min, max }, ParamValue::Int3(v)) => {
                let mut x = *v;
                let mut dragged = false;
                for c in &mut x {
                    dragged |= ui
                        .add(egui::DragValue::new(c).range(*min..=*max))
                        .labelled_by(name)
                        .dragged();
                }
                if x != *v {
                    out = Some((ParamValue::Int3(x), dragged));
                }
            }
            (ParamKind::Choice(options), ParamValue::Text(v)) => {
                let mut x = v.clone();
                egui::ComboBox::from_id_salt(id)
                    .selected_text(x.as_str())
                    .show_ui(ui, |ui| {
                        for o in *options {
                            ui.selectable_value(&mut x, o.to_string(), *o);
                        }
                    });
                if &x != v {
                    out = Some((ParamValue::Text(x), false));
                }
            }
            (ParamKind::Text, ParamValue::Text(v)) => {
                let mut x = v.clone();
                let r = ui
                    .add(egui::TextEdit::singleline(&mut x).desired_width(140.0))
                    .labelled_by(name);
                if &x != v {
                    // typing is one step until the field loses focus
                    out = Some((ParamValue::Text(x), r.has_focus()));
                }
            }
            (_, v) => {
                ui.label(v.display());
            }
        }
    });
    out
}
