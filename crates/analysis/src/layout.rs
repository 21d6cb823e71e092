//! The Foxglove layout of a run (`foxglove-layout.json` in the run
//! folder): the report's figures as zoomable panels over `flight.mcap`, or
//! over the live view (`atitude run --live`), which serves the same
//! channels. Import it in Foxglove (or Lichtblick) with *Layouts → Import
//! from file*.
//!
//! Three tabs:
//! - **Paper figures**: Fig. 2 (true angles), Fig. 3 (true body rates
//!   relative to I), Fig. 4 (the estimation error of each axis with the
//!   filter's ±3σ), from `/atitude/figures` (degrees, no conversion in the
//!   viewer);
//! - **Attitude and wheels**: a 3D panel following the orbit frame, with
//!   the true and the estimated body frames (`/atitude/tf`), and the wheel
//!   momenta and applied torques from `/atitude/truth`;
//! - **Latency**: the largest latency of every hop of the loop's graph per
//!   control period, and the end to end (`/atitude/latency`).
//!
//! Every path is a field of a schema generated from the messages' layouts
//! (the unit test checks each against its schema, `tests/telemetry.rs`
//! against the messages the Python decoder reads).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use atitude_msgs::graph::Graph;
use atitude_msgs::ros2;
use atitude_runtime::log::{FIGURES_TOPIC, LATENCY_TOPIC, TF_TOPIC, channel_topic};
use serde_json::{Value, json};

/// The file name in the run folder.
pub const FILE: &str = "foxglove-layout.json";

const AXES: [&str; 3] = ["roll", "pitch", "yaw"];

/// One plotted series: its message path and its legend.
fn series(path: String, label: &str) -> Value {
    json!({
        "value": path,
        "enabled": true,
        "timestampMethod": "receiveTime",
        "label": label,
    })
}

/// A plot panel's config.
fn plot(title: &str, paths: Vec<Value>) -> Value {
    json!({
        "foxglovePanelTitle": title,
        "paths": paths,
        "showXAxisLabels": true,
        "showYAxisLabels": true,
        "showLegend": true,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": false,
        "isSynced": true,
        "xAxisVal": "timestamp",
    })
}

/// Two panels side by side (`row`) or one above the other (`column`).
fn split(direction: &str, first: Value, second: Value, percent: f64) -> Value {
    json!({
        "direction": direction,
        "first": first,
        "second": second,
        "splitPercentage": percent,
    })
}

/// Panels split evenly along `direction`.
fn even(direction: &str, mut ids: Vec<Value>) -> Value {
    if ids.len() == 1 {
        return ids.remove(0);
    }
    let first = ids.remove(0);
    let n = ids.len() + 1;
    split(direction, first, even(direction, ids), 100.0 / n as f64)
}

/// The layout of a run of `graph`.
pub fn layout(graph: &Graph) -> Value {
    let truth = channel_topic(atitude_msgs::TopicId::Truth);
    let mut panels = serde_json::Map::new();
    let mut add = |id: &str, config: Value| {
        panels.insert(id.to_string(), config);
        Value::String(id.to_string())
    };

    // tab 1: the paper's figures
    let fig2 = add(
        "Plot!fig2",
        plot(
            "Fig. 2: true attitude [deg]",
            AXES.iter()
                .enumerate()
                .map(|(i, a)| series(format!("{FIGURES_TOPIC}.angles_deg[{i}]"), a))
                .collect(),
        ),
    );
    let fig3 = add(
        "Plot!fig3",
        plot(
            "Fig. 3: true body rates relative to I [deg/s]",
            ["wx", "wy", "wz"]
                .iter()
                .enumerate()
                .map(|(i, a)| series(format!("{FIGURES_TOPIC}.rate_bi_deg_s[{i}]"), a))
                .collect(),
        ),
    );
    let fig4: Vec<Value> = AXES
        .iter()
        .enumerate()
        .map(|(i, a)| {
            add(
                &format!("Plot!fig4_{a}"),
                plot(
                    &format!("Fig. 4: {a} estimation error and ±3σ [deg]"),
                    vec![
                        series(format!("{FIGURES_TOPIC}.error_deg[{i}]"), "error"),
                        series(format!("{FIGURES_TOPIC}.three_sigma_deg[{i}]"), "+3σ"),
                        series(format!("{FIGURES_TOPIC}.minus_three_sigma_deg[{i}]"), "−3σ"),
                    ],
                ),
            )
        })
        .collect();
    let figures = split(
        "column",
        even("row", vec![fig2, fig3]),
        even("row", fig4),
        50.0,
    );

    // tab 2: the attitude in 3D, the wheels
    let frames = [
        ros2::ORBIT_FRAME,
        ros2::BODY_FRAME,
        ros2::BODY_ESTIMATED_FRAME,
    ];
    let three_d = add(
        "3D!attitude",
        json!({
            "foxglovePanelTitle": "attitude: body (true) and body_estimated in the orbit frame",
            "followTf": ros2::ORBIT_FRAME,
            "followMode": "follow-pose",
            "scene": { "transforms": { "axisScale": 2.0, "labelSize": 0.3 } },
            "cameraState": {
                "distance": 8.0,
                "perspective": true,
                "phi": 60.0,
                "thetaOffset": 45.0,
                "targetOffset": [0.0, 0.0, 0.0],
                "fovy": 45.0,
                "near": 0.01,
                "far": 1000.0
            },
            "transforms": frames
                .iter()
                .map(|f| (format!("frame:{f}"), json!({ "visible": true })))
                .collect::<serde_json::Map<_, _>>(),
            "topics": { TF_TOPIC: { "visible": true } },
            "layers": {
                "grid": { "layerId": "foxglove.Grid", "visible": true, "frameId": ros2::ORBIT_FRAME, "size": 10, "divisions": 10 }
            }
        }),
    );
    let momenta = add(
        "Plot!wheel_momenta",
        plot(
            "wheel momenta [N m s]",
            ["hx", "hy", "hz"]
                .iter()
                .enumerate()
                .map(|(i, a)| series(format!("{truth}.h_wheel_b_nms[{i}]"), a))
                .collect(),
        ),
    );
    let torques = add(
        "Plot!torques",
        plot(
            "control torque applied to the body [N m]",
            ["ux", "uy", "uz"]
                .iter()
                .enumerate()
                .map(|(i, a)| series(format!("{truth}.torque_applied_b_nm[{i}]"), a))
                .collect(),
        ),
    );
    let attitude = split("row", three_d, even("column", vec![momenta, torques]), 50.0);

    // tab 3: latency per hop
    let mut hops: Vec<Value> = graph
        .hops()
        .into_iter()
        .map(|(input, role, _)| {
            let name = ros2::hop_name(input, role);
            series(
                format!("{LATENCY_TOPIC}.{name}_max_us"),
                &format!("{} → {role}", input.short()),
            )
        })
        .collect();
    hops.push(series(
        format!("{LATENCY_TOPIC}.end_to_end_max_us"),
        "end to end",
    ));
    let latency = add(
        "Plot!latency",
        plot("latency per hop, largest per control period [µs]", hops),
    );

    add(
        "Tab!atitude",
        json!({
            "activeTabIdx": 0,
            "tabs": [
                { "title": "Paper figures", "layout": figures },
                { "title": "Attitude and wheels", "layout": attitude },
                { "title": "Latency", "layout": latency },
            ]
        }),
    );
    json!({
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1.0 },
        "layout": "Tab!atitude",
    })
}

/// Every message path of a layout (`/atitude/figures.angles_deg[0]`, …).
pub fn paths(layout: &Value) -> Vec<String> {
    let mut v = Vec::new();
    if let Some(panels) = layout["configById"].as_object() {
        for p in panels.values() {
            for s in p["paths"].as_array().into_iter().flatten() {
                if let Some(x) = s["value"].as_str() {
                    v.push(x.to_string());
                }
            }
        }
    }
    v
}

/// Write the layout of a run of `graph` into the run folder `dir`.
pub fn write(dir: &Path, graph: &Graph) -> anyhow::Result<PathBuf> {
    let path = dir.join(FILE);
    let text = serde_json::to_string_pretty(&layout(graph))?;
    std::fs::write(&path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use atitude_msgs::graph::LOOP;

    /// The schema text of a channel, as the log writes it.
    fn schema_of(topic: &str) -> String {
        if topic == FIGURES_TOPIC {
            return ros2::figures_schema().text;
        }
        if topic == LATENCY_TOPIC {
            let names: Vec<String> = LOOP
                .hops()
                .into_iter()
                .map(|(i, r, _)| ros2::hop_name(i, r))
                .collect();
            return ros2::latency_schema(&names).text;
        }
        let t = atitude_runtime::log::topic_of_channel(topic).expect("a loop channel");
        ros2::schema(t).text
    }

    #[test]
    fn every_path_is_a_field_of_its_channels_schema() {
        let l = layout(&LOOP);
        let paths = paths(&l);
        assert!(paths.len() >= 20, "{paths:?}");
        for p in &paths {
            let (topic, field) = p.split_once('.').expect("topic.field");
            let (name, index) = match field.split_once('[') {
                Some((n, i)) => (n, i.trim_end_matches(']').parse::<usize>().ok()),
                None => (field, None),
            };
            let text = schema_of(topic);
            let line = text
                .lines()
                .find(|l| l.split_whitespace().nth(1) == Some(name))
                .unwrap_or_else(|| panic!("{p}: no field `{name}` in\n{text}"));
            let ty = line.split_whitespace().next().expect("a type");
            match index {
                Some(i) => {
                    let n: usize = ty
                        .split_once('[')
                        .and_then(|(_, n)| n.trim_end_matches(']').parse().ok())
                        .unwrap_or_else(|| panic!("{p}: `{ty}` is not a fixed array"));
                    assert!(i < n, "{p}: index {i} of {ty}");
                }
                None => assert_eq!(ty, "float64", "{p}"),
            }
        }
        // one latency series per hop of the graph, and the end to end
        let lat = paths
            .iter()
            .filter(|p| p.starts_with(LATENCY_TOPIC))
            .count();
        assert_eq!(lat, LOOP.hops().len() + 1);
        // the 3D panel shows the frames of the tf channel
        let three_d = &l["configById"]["3D!attitude"];
        assert_eq!(three_d["followTf"], ros2::ORBIT_FRAME);
        assert_eq!(three_d["topics"][TF_TOPIC]["visible"], true);
        // every panel the tabs name exists
        let text = l.to_string();
        for id in l["configById"].as_object().expect("panels").keys() {
            assert!(
                text.matches(&format!("\"{id}\"")).count() >= 2,
                "{id} unused"
            );
        }
    }
}
