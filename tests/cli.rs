//! The `gins` binary as a user runs it: output content, JSON shape, and configuration errors.

use std::process::Command;

fn gins(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gins")).args(args).output().expect("gins runs")
}

/// A fresh directory for one test's files, named by `tag` and this process (the caller removes
/// it when done).
fn scratch_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gins-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn budget_json_has_the_documented_shape_and_physics() {
    let out = gins(&["budget", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["duration_s"], 120.0);
    let gyro = v["gyro"].as_array().unwrap();
    let accel = v["accel"].as_array().unwrap();
    assert_eq!((gyro.len(), accel.len()), (3, 3));
    for (row, (drift, paper_p)) in gyro.iter().zip([(10.0, 140.0), (100.0, 1400.0), (1000.0, 14000.0)]) {
        assert_eq!(row["drift_deg_per_h"], drift);
        assert_eq!(row["paper_position_m"], paper_p);
        let p = row["position_m"].as_f64().unwrap();
        // g·ε·t³/6 with g ≈ 9.81 at 54° N: 136.9 m per 10 °/h, less at 1000 °/h (large tilt).
        assert!(p > 0.95 * 13.69 * drift && p < 1.01 * 13.69 * drift, "{row}");
        for key in ["velocity_m_per_s", "analytic_position_m", "analytic_velocity_m_per_s", "paper_velocity_m_per_s"] {
            assert!(row[key].as_f64().is_some(), "{key} missing in {row}");
        }
    }
    for (row, error_g) in accel.iter().zip([1e-4, 1e-3, 1e-2]) {
        assert_eq!(row["error_g"], error_g);
        let v = row["velocity_m_per_s"].as_f64().unwrap();
        // b·t = error_g · 9.80665 · 120.
        assert!((v / (error_g * 9.80665 * 120.0) - 1.0).abs() < 0.005, "{row}");
    }
}

#[test]
fn budget_table_explains_the_disagreement() {
    let out = gins(&["budget"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("Table 3") && text.contains("Table 4") && text.contains("Why they differ"), "{text}");
    assert!(text.contains("t = 2·δp/δv = 178 s"), "{text}");
}

#[test]
fn sensors_lists_the_paper_parts_and_current_imus() {
    let out = gins(&["sensors"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for name in ["ADXL150", "ADXL105", "ADXL190", "ADXL202", "XMMFA1000", "MMAS250", "MMAS500", "ADXRS150", "BAE-50",
        "BAE-200", "BAE-75", "Epson-100", "O-Navi-150", "MEMSens-150", "MEMSens-300", "MEMSens-1200", "adis16465",
        "bmi088", "icm42688p", "ism330dhcx"]
    {
        assert!(text.contains(name), "{name} missing from the listing");
    }
    let out = gins(&["sensors", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["gyro"].as_array().unwrap().len(), 13);
}

#[test]
fn a_bad_catalog_names_file_line_and_key_and_fails() {
    let dir = scratch_dir("cli-test");
    let path = dir.join("bad.toml");
    std::fs::write(&path, "[[gyro]]\nname = \"x\"\nsource = \"s\"\nrange_dps = 1.0\n").unwrap();
    let out = gins(&["sensors", "--catalog", path.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("bad.toml:4:") && err.contains("range_dps"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

/// A recording of the repository's `data/`.
fn data(path: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(path);
    assert!(p.exists(), "{} is missing from the repository's data/", p.display());
    p.to_string_lossy().into_owned()
}

/// The times of every fix `gins gnss` decodes from a recording of `data/` (s, its time base).
fn gnss_epochs(path: &str) -> Vec<f64> {
    let path = path.strip_prefix("data/").unwrap_or(path);
    let out = gins(&["gnss", &data(path), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    text.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["t"].as_f64()).collect()
}

#[test]
fn gnss_json_lines_and_summary_for_a_real_ubx_log() {
    let out = gins(&["gnss", &data("rtklib-walk/gnss_1730.ubx"), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("each line is JSON")).collect();
    let (summary, fixes) = lines.split_last().unwrap();
    assert_eq!(fixes.len(), 536);
    for f in fixes {
        for key in ["t", "lat_deg", "lon_deg", "h_m", "fix", "sats", "sigma_h_m"] {
            assert!(!f[key].is_null(), "{key} missing in {f}");
        }
        assert!((f["lat_deg"].as_f64().unwrap() - 40.0967).abs() < 0.001);
    }
    assert_eq!(summary["summary"]["decoded"], 536);
    assert_eq!(summary["summary"]["skipped"]["ubx RXM-RAWX (not a fix)"], 536);
}

#[test]
fn gnss_detects_pos_and_reports_counts_in_text() {
    let out = gins(&["gnss", &data("rtklib-drive/gnss_1934_sf.pos")]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("(Pos): 2197 fixes decoded, 0 skipped"), "{}", text.lines().last().unwrap_or(""));
}

#[test]
fn gnss_refuses_an_unrecognizable_file_with_a_reason() {
    let dir = scratch_dir("gnss-cli");
    let path = dir.join("noise.bin");
    std::fs::write(&path, (0..5000u32).map(|i| (i * 7919 % 251) as u8).filter(|b| *b != 0xB5).collect::<Vec<_>>()).unwrap();
    let out = gins(&["gnss", path.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not recognizable"));
    // Forced as NMEA, the same bytes are read, counted as skipped, and the command succeeds.
    let out = gins(&["gnss", path.to_str().unwrap(), "--format", "nmea", "--json"]);
    assert!(out.status.success());
    let last: serde_json::Value = serde_json::from_str(String::from_utf8(out.stdout).unwrap().lines().last().unwrap()).unwrap();
    assert_eq!(last["summary"]["decoded"], 0);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sim_json_and_output_files() {
    let dir = std::env::temp_dir().join(format!("gins-sim-cli-{}", std::process::id()));
    let out = gins(&["sim", "--runs", "2", "--seed", "5", "--errors", "modelled", "--json", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["runs"], 2);
    let outages = v["outages"].as_array().unwrap();
    assert_eq!(outages.len(), 3);
    for (o, d) in outages.iter().zip([10.0, 30.0, 60.0]) {
        assert_eq!(o["duration_s"], d);
        let (mean, p95, sigma) = (o["max_horizontal_m_mean"].as_f64().unwrap(), o["max_horizontal_m_p95"].as_f64().unwrap(), o["predicted_sigma_horizontal_m"].as_f64().unwrap());
        assert!(mean > 0.0 && p95 >= mean && sigma > 0.0, "{o}");
    }
    assert!(v["rms_horizontal_m_with_gnss"].as_f64().unwrap() < 1.0);
    let nees = &v["nees"];
    let bounds = nees["bounds"].as_array().unwrap();
    assert!(bounds[0].as_f64().unwrap() < 1.0 && bounds[1].as_f64().unwrap() > 1.0);
    for k in ["position", "velocity", "attitude"] {
        assert!(nees[k].as_f64().unwrap() > 0.0, "{k}");
    }
    for f in ["run0.csv", "report.json", "horizontal_error.svg", "horizontal_error.png", "error_vs_outage.svg", "error_vs_outage.png", "plan_view.svg", "plan_view.png"] {
        assert!(dir.join(f).metadata().map(|m| m.len() > 100).unwrap_or(false), "{f} missing");
    }
    // Run 0's error with its 3σ, its three windows shaded and the stretch after each marked;
    // its plan view with the truth, the solution and the withheld stretches.
    svg_shows(&dir.join("horizontal_error.svg"), &["|error|", "3σ predicted"], 3);
    svg_shows(&dir.join("plan_view.svg"), &["truth", "solution", "solution, GNSS withheld"], 0);
    std::fs::remove_dir_all(dir).ok();
}

/// The simulated car with the paper's Analog Devices parts (ADXRS150 gyros, ADXL105
/// accelerometers) cruises the straight after its circle at a steady 8 m/s through its 60 s
/// outage. An IMU-only stillness detector calls that rest (nothing in the sensors tells them
/// apart), and the gate, asked again at every sample while the outage grows the velocity σ,
/// used to accept it in the end: 8 m/s of velocity error with a σ of 8 mm/s, a velocity ANEES
/// of 4341 over 3 runs. A rest the gate refuses now stays refused until the detector sees
/// motion (`gins_fusion::nav::aid::zupt`): over 10 runs the three ANEES are inside their
/// bounds, and no epoch has its velocity error beyond 10σ.
#[test]
fn a_steady_cruise_through_an_outage_is_not_taken_for_a_stop() {
    let dir = scratch_dir("cruise");
    let out = gins(&["sim", "--scenario", "ground-drive", "--sensor", "paper-adi", "--runs", "10", "--json", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let nees = &v["nees"];
    let bounds = (nees["bounds"][0].as_f64().unwrap(), nees["bounds"][1].as_f64().unwrap());
    for k in ["position", "velocity", "attitude"] {
        let x = nees[k].as_f64().unwrap();
        assert!((bounds.0..=bounds.1).contains(&x), "{k} ANEES {x} outside {bounds:?}");
    }
    // Run 0's epochs: the velocity NEES over its 3 dof; 10σ on one axis is a NEES of 100.
    let csv = std::fs::read_to_string(dir.join("run0.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "nees_vel").unwrap();
    let worst = csv.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap()).fold(0.0, f64::max);
    assert!(worst < 100.0, "velocity NEES {worst} at its worst epoch");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// An SVG of `crate::report::plot`: each legend entry there, `windows` outage bands and as
/// many after-window bands, and markers where a series is drawn as points (a plan view's
/// withheld stretch).
fn svg_shows(path: &std::path::Path, legend: &[&str], windows: usize) {
    let svg = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for name in legend {
        assert!(svg.contains(&format!(">{name}</text>")), "{}: no {name:?}", path.display());
    }
    assert_eq!(svg.matches("fill=\"#ffd8a8\"").count(), windows, "{}: outage bands", path.display());
    assert_eq!(svg.matches("fill=\"#cfe3ff\"").count(), windows, "{}: after-window bands", path.display());
    if legend.iter().any(|l| l.contains("withheld")) {
        assert!(svg.matches("<circle").count() > 10, "{}: the withheld stretch", path.display());
    }
}

/// `gins replay --out`: per outage length its error with the 3σ envelope, the windows and the
/// stretch after each; a plan view of the longest outages' pass.
#[test]
fn replay_out_draws_each_length_with_its_envelope_and_a_plan_view() {
    let dir = scratch_dir("replay-out");
    let out = gins(&["replay", "--config", "config/datasets/rtklib-drive.toml", "--mode", "ground", "--json", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for o in report["outages"].as_array().unwrap() {
        let l = o["duration_s"].as_f64().unwrap();
        svg_shows(&dir.join(format!("horizontal_error_{l}s.svg")), &["|error|", "3σ predicted"], o["windows"].as_array().unwrap().len());
    }
    svg_shows(&dir.join("plan_view.svg"), &["reference", "solution", "solution, GNSS withheld"], 0);
    assert!(dir.join("plan_view.png").exists());
    std::fs::remove_dir_all(&dir).ok();
}


/// A sweep in shards: `--seeds 1..4` and `--seeds 5..8`, merged, are the report of `--runs 8`
/// to the last bit (timing fields aside), and so is that run on one thread instead of every
/// core. Merging refuses a seed twice and a shard of another experiment, naming the file.
#[test]
fn sim_shards_merge_into_the_report_of_one_run_and_jobs_change_nothing() {
    let dir = scratch_dir("shards");
    let ground = ["--scenario", "ground-drive", "--outages", "windows:100+10,200+30"];
    let report = |extra: &[&str]| {
        let out = gins(&[&["sim", "--json"][..], &ground[..], extra].concat());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        out.stdout
    };
    let timeless = |bytes: &[u8]| {
        let mut v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
        for k in ["wall_s", "imu_samples_per_s"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    let (a, b) = (dir.join("a.json"), dir.join("b.json"));
    std::fs::write(&a, report(&["--seeds", "1..4"])).unwrap();
    std::fs::write(&b, report(&["--seeds", "5..8"])).unwrap();
    let shard: serde_json::Value = serde_json::from_slice(&std::fs::read(&a).unwrap()).unwrap();
    assert_eq!(shard["runs"].as_array().map(Vec::len), Some(4), "a shard keeps its runs");
    let whole = timeless(&report(&["--runs", "8"]));
    let serial = timeless(&report(&["--runs", "8", "--jobs", "1"]));
    let out = gins(&["sim", "merge", b.to_str().unwrap(), a.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let merged = timeless(&out.stdout);
    assert_eq!(whole["runs"], 8);
    assert_eq!(merged, whole);
    assert_eq!(serial, whole);
    let out = gins(&["sim", "merge", a.to_str().unwrap(), a.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("seed 1 is in more than one shard"));
    let other = dir.join("other.json");
    std::fs::write(&other, report(&["--seeds", "9..9", "--sensor", "bmi088"])).unwrap();
    let out = gins(&["sim", "merge", a.to_str().unwrap(), other.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("other.json is of another experiment"));
    std::fs::remove_dir_all(&dir).ok();
}
#[test]
fn sim_refuses_a_bad_outage_spec_with_the_forms() {
    let out = gins(&["sim", "--runs", "1", "--outages", "sometimes"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("windows:START+DUR"));
}

/// `gins calibrate` on a simulated ADIS16465 at rest: the JSON has the documented shape, each
/// gyro estimate agrees with the sensor's drawn bias within the floor the unknown heading and
/// the instability leave, and the correction cuts the heading drift.
#[test]
fn calibrate_json_shape_and_effect() {
    let out = gins(&["calibrate", "--sensor", "adis16465", "--duration", "120", "--window", "60", "--drift", "60", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let axes = v["axes"].as_array().unwrap();
    assert_eq!(axes.len(), 3);
    for (a, name) in axes.iter().zip(["x", "y", "z"]) {
        assert_eq!(a["axis"], name);
        assert!(a["sigma"].as_f64().unwrap() > 0.0 && a["bias_estimate"].as_f64().unwrap().is_finite());
        assert!(a["gain"].as_f64().unwrap() < 1e-3, "the gain has fallen toward 0");
    }
    let d = &v["drift"];
    for k in ["roll", "pitch", "heading"] {
        assert!(d[k]["raw_deg"].as_f64().unwrap().is_finite() && d[k]["calibrated_deg"].as_f64().unwrap().is_finite());
    }
    let ratio = d["heading"]["raw_deg"].as_f64().unwrap().abs() / d["heading"]["calibrated_deg"].as_f64().unwrap().abs();
    assert!(ratio > 3.0, "heading drift ratio {ratio}");
}

/// `gins calibrate --out DIR` draws the paper's Figs. 5 and 6: the estimates and the gain over
/// the window, and the drift without and with the correction after it.
#[test]
fn calibrate_plots_estimate_gain_and_drift() {
    let dir = std::env::temp_dir().join(format!("gins-calibrate-{}", std::process::id()));
    let out = gins(&["calibrate", "--sensor", "adis16465", "--duration", "60", "--window", "30", "--drift", "30", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for name in ["estimate", "gain", "drift"] {
        for ext in ["svg", "png"] {
            let f = dir.join(format!("{name}.{ext}"));
            assert!(std::fs::metadata(&f).is_ok_and(|m| m.len() > 1000), "{} missing or empty", f.display());
        }
    }
    let drift = std::fs::read_to_string(dir.join("drift.svg")).unwrap();
    for legend in ["roll raw", "roll calibrated", "pitch raw", "pitch calibrated", "heading raw", "heading calibrated"] {
        assert!(drift.contains(legend), "the drift plot has no series {legend}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `gins spin` on the shipped scenario: the JSON has the documented shape, the conventional
/// triad saturates, and the two skewed gyros keep sin γ, cos γ and the yaw/pitch rates where
/// the triad loses them.
#[test]
fn spin_two_skewed_gyros_follow_a_roll_the_triad_cannot() {
    let out = gins(&["spin", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["orthogonal_saturated_fraction"], 1.0);
    assert!(v["max_skewed_gyro_rate_deg_per_s"].as_f64().unwrap() < v["gyro_range_deg_per_s"].as_f64().unwrap());
    let (two, tri) = (&v["two_skewed_gyros"], &v["orthogonal_triad"]);
    for k in ["roll_rate_deg_per_s", "sin_cos_roll", "yaw_rate_deg_per_s", "pitch_rate_deg_per_s", "yaw_deg", "pitch_deg", "command_resolution"] {
        assert!(two[k]["rms"].as_f64().unwrap() <= two[k]["max"].as_f64().unwrap(), "{k}");
        assert!(two[k]["rms"].as_f64().unwrap() < tri[k]["rms"].as_f64().unwrap(), "{k}: two gyros should beat the saturated triad");
    }
    assert!(two["sin_cos_roll"]["rms"].as_f64().unwrap() < 0.2 && tri["sin_cos_roll"]["rms"].as_f64().unwrap() > 0.5);
    assert!(two["yaw_rate_deg_per_s"]["rms"].as_f64().unwrap() < 1.0, "{two}");
}

/// `gins replay` of the recorded drive in its general mode, on its outage schedule: the JSON has
/// the documented shape, every window lies inside the recording, the solution is at least as
/// good as the peer filter's published figures at 10 and 30 s, within a few cm of RTK with
/// GNSS, every window's error inside the 3σ predicted at each epoch, and every fix of the file
/// is accounted for: fused, or refused under a reason.
#[test]
fn replay_of_the_drive_scores_against_rtk() {
    let out = Command::new(env!("CARGO_BIN_EXE_gins"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["replay", "--config", "config/datasets/rtklib-drive.toml", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let outages = v["outages"].as_array().unwrap();
    let fixes = gnss_epochs("data/rtklib-drive/gnss_1934_sf.pos");
    let (first_fix, last_fix) = (fixes[0], fixes[fixes.len() - 1]);
    for o in outages {
        let windows = o["windows"].as_array().unwrap();
        assert!(!windows.is_empty(), "{o}");
        for w in windows {
            let start = w["start_s"].as_f64().unwrap();
            assert!(start > first_fix && start < last_fix, "a window at {start} s outside the file's {first_fix}–{last_fix} s");
        }
    }
    for o in outages {
        for w in o["windows"].as_array().unwrap() {
            for k in ["max_horizontal_m", "rms_horizontal_m", "predicted_sigma_horizontal_m"] {
                assert!(w[k].as_f64().unwrap() > 0.0, "{k} in {w}");
            }
            assert!(w["max_normalized_horizontal"].as_f64().unwrap() <= 3.0, "{w}");
            assert!(w["max_horizontal_m"].as_f64().unwrap() <= 3.0 * w["sigma_at_max_horizontal_m"].as_f64().unwrap(), "{w}");
            // Once GNSS is back, the first fixes are fused and the error is inside 3σ within
            // 2 s, with nothing refused over the 10 s after (the last
            // window's interval is cut short by the file's end: 18 epochs).
            let after = &w["after_window"];
            assert!(after["back_inside_3_sigma_s"].as_f64().unwrap() <= 2.0 && after["fixes_refused"] == 0 && after["epochs"].as_u64().unwrap() >= 15, "{w}");
        }
        // The scored pass's refusals: the same 8 float epochs, none gated.
        let rejected = o["gnss_rejected_by_reason"].as_object().unwrap();
        assert!(rejected["fix_type"] == 8 && !rejected.contains_key("gate"), "{o}");
    }
    assert!(v["reference"].as_str().unwrap().contains("RTK-fixed"), "{}", v["reference"]);
    let mean_max = |i: usize| outages[i]["mean_max_horizontal_m"].as_f64().unwrap();
    assert!(mean_max(0) < 4.3 && mean_max(1) < 37.0, "10 s {:.2} m, 30 s {:.1} m", mean_max(0), mean_max(1));
    assert!(v["rms_horizontal_m_with_gnss"].as_f64().unwrap() < 0.09);
    // Four passes of the drive's 53 720 samples (54 858 rows, 1138 repeats dropped).
    assert!(v["imu_samples"].as_u64().unwrap() > 4 * 53_000 && v["wall_s"].as_f64().unwrap() > 0.0);
    // Every fix not fused has its reason: the file's 8 float epochs (fixed-only), and those
    // before the filter starts (at rest, then until the car passes 5 m/s); none gated.
    let pass = &v["pass_without_outages"];
    let rejected = pass["gnss_rejected_by_reason"].as_object().unwrap();
    assert_eq!(rejected.get("fix_type").and_then(|n| n.as_u64()), Some(8), "{pass}");
    assert!(rejected["not_aligned"].as_u64().unwrap() > 100 && !rejected.contains_key("gate"), "{pass}");
    let accounted = pass["gnss_fused"].as_u64().unwrap() + rejected.values().map(|n| n.as_u64().unwrap()).sum::<u64>();
    assert_eq!(accounted as usize, fixes.len() - 1, "of the file's {} epochs, all but the one that starts the filter: {pass}", fixes.len());
    // Aligned on the rest, headed by the course once past 5 m/s.
    let a = &v["alignment"];
    assert!(a["start_s"].is_null() && a["mode_used"].as_str().unwrap().contains("GNSS course"), "{a}");
    let after = a["navigating_after_s"].as_f64().unwrap();
    assert!(after > 33.0 && after < 60.0 && a["attitude_sigma_deg"].as_f64().unwrap() > 0.0, "{a}");
}

/// A dataset's `reference = FILE`: the drive scored against a CSV trajectory made of its own
/// RTK-fixed epochs moved 1 m north, with the attitude of gins's solution turned 2° in yaw.
/// The GNSS input is unchanged, so the solution is the same; the scores are against the CSV:
/// an RMS with GNSS of 1 m and an attitude RMS of 2°, the same epochs scored in each window
/// as against the RTK, and every window's max within 1 m of its max against the RTK.
#[test]
fn an_independent_reference_file_is_what_the_replay_scores_against() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = scratch_dir("reference");
    let solution = dir.join("solution.csv");
    let run = |config: &std::path::Path, extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_gins")).current_dir(root).args(["replay", "--json", "--config"]).arg(config).args(extra).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let drive = root.join("config/datasets/rtklib-drive.toml");
    let against_rtk = run(&drive, &["--solution", solution.to_str().unwrap()]);
    // The solution's attitude by time (100 Hz), to give the reference epochs an attitude.
    let text = std::fs::read_to_string(&solution).unwrap();
    let columns: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| columns.iter().position(|c| *c == name).unwrap();
    let (t, roll, pitch, yaw) = (col("t_s"), col("roll_deg"), col("pitch_deg"), col("yaw_deg"));
    let attitudes: Vec<[f64; 4]> = text
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[t], v[roll], v[pitch], v[yaw]]
        })
        .collect();
    let mut csv = String::from("gps_time_s,lat_deg,lon_deg,h_m,roll_deg,pitch_deg,yaw_deg\n");
    let mut fixes = gins::input::gnss_file::GnssStream::open(&root.join("data/rtklib-drive/gnss_1934_sf.pos")).unwrap();
    while let Some(f) = fixes.next_fix().unwrap() {
        if f.fix != gins_fusion::gnss_fix::FixType::RtkFixed {
            continue;
        }
        let north = gins_fusion::earth::displaced(&f.position, &gins_fusion::Vec3::new(1.0, 0.0, 0.0));
        let i = attitudes.partition_point(|a| a[0] < f.t_s).min(attitudes.len() - 1);
        let a = if i > 0 && f.t_s - attitudes[i - 1][0] < attitudes[i][0] - f.t_s { attitudes[i - 1] } else { attitudes[i] };
        let (lat, lon) = (north.lat_rad.to_degrees(), north.lon_rad.to_degrees());
        csv += &format!("{:.3},{lat:.10},{lon:.10},{:.4},{},{},{}\n", f.t_s, north.h_m, a[1], a[2], a[3] + 2.0);
    }
    std::fs::write(dir.join("reference.csv"), csv).unwrap();
    let config = std::fs::read_to_string(&drive).unwrap().replace("gnss = \"data/rtklib-drive/gnss_1934_sf.pos\"\n", &format!("gnss = \"data/rtklib-drive/gnss_1934_sf.pos\"\nreference = {:?}\n", dir.join("reference.csv")));
    assert!(config.contains("reference ="));
    std::fs::write(dir.join("drive.toml"), config).unwrap();
    let against_csv = run(&dir.join("drive.toml"), &[]);
    assert!(against_csv["reference"].as_str().unwrap().ends_with("reference.csv"));
    let rms = against_csv["rms_horizontal_m_with_gnss"].as_f64().unwrap();
    assert!((rms - 1.0).abs() < 0.05, "RMS with GNSS {rms} m against a reference 1 m north");
    let attitude = against_csv["rms_attitude_deg_with_gnss"].as_f64().unwrap();
    assert!((attitude - 2.0).abs() < 0.2, "attitude RMS {attitude}° against a reference turned 2°");
    assert!(against_rtk.get("rms_attitude_deg_with_gnss").is_none(), "an RTK reference has no attitude");
    for (a, b) in against_rtk["outages"].as_array().unwrap().iter().zip(against_csv["outages"].as_array().unwrap()) {
        for (wa, wb) in a["windows"].as_array().unwrap().iter().zip(b["windows"].as_array().unwrap()) {
            assert_eq!(wa["epochs"], wb["epochs"], "{wa} {wb}");
            let (ma, mb) = (wa["max_horizontal_m"].as_f64().unwrap(), wb["max_horizontal_m"].as_f64().unwrap());
            assert!((ma - mb).abs() <= 1.0 + 1e-6, "{ma} against RTK, {mb} against the CSV");
            assert!(wb["max_attitude_error_deg"].as_f64().is_some(), "{wb}");
        }
    }
}

/// `gins replay --start-s`: the drive begun at 243400 s (9.6 m/s), 243550 s (16 m/s) and
/// 243620 s (the parking lot's turns, 5 m/s), in both modes. The files before it are skipped;
/// the navigator sees a moving car, does not level on it, aligns in motion (velocity
/// matching) and navigates within 5 s; with GNSS it is within 3 cm RMS of RTK, and every
/// later outage window stays inside its 3σ.
#[test]
fn a_replay_started_on_the_move_aligns_in_motion() {
    for (start, mode) in [(243_400.0, "general"), (243_550.0, "ground"), (243_620.0, "general"), (243_620.0, "ground")] {
        let out = Command::new(env!("CARGO_BIN_EXE_gins"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["replay", "--config", "config/datasets/rtklib-drive.toml", "--json", "--mode", mode, "--start-s", &start.to_string()])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let a = &v["alignment"];
        assert_eq!(a["start_s"], start);
        assert!(a["mode_used"].as_str().unwrap().starts_with("in motion"), "{a}");
        assert!(a["navigating_after_s"].as_f64().unwrap() < 5.0, "{start} {mode}: {a}");
        let pass = &v["pass_without_outages"];
        assert_eq!(pass["navigator"]["in_motion_alignments"], 1, "{pass}");
        assert_eq!(pass["navigator"]["levelling_restarts"].as_u64().map(|n| n > 0), Some(true), "{pass}");
        let rms = v["rms_horizontal_m_with_gnss"].as_f64().unwrap();
        assert!(rms < 0.03, "{start} {mode}: {rms} m RMS");
        let outages = v["outages"].as_array().unwrap();
        assert!(!outages.is_empty());
        for o in outages {
            let windows = o["windows"].as_array().unwrap().len() as u64;
            assert_eq!(o["inside_3_sigma"].as_u64(), Some(windows), "{start} {mode}: {o}");
        }
    }
}

/// Started on the move, the white noise is what the moving window's second differences show
/// (an upper bound: they also hold the engine's vibration), and the outage forecasts lower it
/// towards the datasheet's (`gins_fusion::nav::forecast`, `Forecast::floor`). The drive begun
/// at 243550 s (16 m/s), general mode: at the end every axis's white noise is below the
/// moving window's measure and not below the datasheet's, every window is inside 3σ, and the
/// median of the windows' worst error/σ is at least 0.5. Held at the moving window's measure,
/// as before, σ was generous: that median was 0.26.
#[test]
fn a_moving_start_lowers_its_white_noise_from_the_moving_measure_by_its_forecasts() {
    let dir = scratch_dir("moving-start-noise");
    let held = drive_config_with(&dir, "held.toml", &[("\n[navigator]\n", "\n[navigator]\nwhite_noise_forecasts = false\n")]);
    let white = |v: &serde_json::Value| {
        let w = &v["pass_without_outages"]["white_noise"];
        let axes = |k: &str| w[k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>();
        (axes("arw_deg_per_sqrt_h"), axes("vrw_m_per_s_per_sqrt_h"))
    };
    let args = ["--start-s", "243550"];
    let moving = white(&replay_json(&held, &args));
    let v = replay_json(std::path::Path::new("config/datasets/rtklib-drive.toml"), &args);
    let lowered = white(&v);
    // The drive's part, the ISM330DHCX: 0.3 °/√h, 60 µg/√Hz = 0.0353 m/s/√h.
    let datasheet = (0.3, 60e-6 * 9.80665 * 60.0);
    println!("white noise on the move {moving:?}, at the end {lowered:?}");
    for (m, l) in moving.0.iter().zip(&lowered.0) {
        assert!(*l < *m && *l >= datasheet.0 * (1.0 - 1e-9), "ARW {l} against {m} on the move");
    }
    for (m, l) in moving.1.iter().zip(&lowered.1) {
        assert!(*l < *m && *l >= datasheet.1 * (1.0 - 1e-6), "VRW {l} against {m} on the move");
    }
    let mut worst: Vec<f64> = v["outages"].as_array().unwrap().iter().flat_map(|o| o["windows"].as_array().unwrap().iter().map(|w| w["max_normalized_horizontal"].as_f64().unwrap())).collect();
    worst.sort_by(f64::total_cmp);
    let median = if worst.len() % 2 == 1 { worst[worst.len() / 2] } else { 0.5 * (worst[worst.len() / 2 - 1] + worst[worst.len() / 2]) };
    println!("windows' worst error/σ {worst:?}, median {median}");
    assert!(worst.last().is_some_and(|w| *w <= 3.0), "{worst:?}");
    assert!(median >= 0.5, "{worst:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The drive with the paper's wide-range part, `paper-memsens-1200`: its MMAS250
/// accelerometers' turn-on bias of 500 mg leaves the levelling a tilt σ of 27°, beyond the
/// error state's small angle. The levelling at rest refuses to start the filter, counted
/// (`levelled_tilt_refused`), and the replay says it never navigated; before, it navigated
/// after 55.5 s with that σ, and the simulator's attitude ANEES for the part was 31.
#[test]
fn a_levelling_whose_tilt_is_beyond_the_small_angle_does_not_start() {
    let dir = scratch_dir("memsens");
    let config = drive_config_with(&dir, "memsens.toml", &[("sensor = \"ism330dhcx\"\n", "sensor = \"paper-memsens-1200\"\n")]);
    let v = replay_json(&config, &["--outages", "none"]);
    assert!(v["alignment"]["navigating_after_s"].is_null(), "{}", v["alignment"]);
    let n = &v["pass_without_outages"]["navigator"];
    assert!(n["levelled_tilt_refused"].as_u64().unwrap() >= 1, "{n}");
    assert_eq!(n["transitions"]["started_at_rest"], 0, "{n}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The drive with gins configured as the peer filter (its noise figures, RTKLIB's σ as
/// reported, no gate: `rtklib-drive-as-peer.toml`) gives the peer's published figures at 10
/// and 30 s, 4.3 and 37 m, within 20 %: the same inputs through the same kind of filter agree.
#[test]
fn replay_configured_as_the_peer_gives_the_peers_figures() {
    let run = |config: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_gins"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["replay", "--config", config, "--json"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let v = run("config/datasets/rtklib-drive-as-peer.toml");
    let mean_max = |i: usize| v["outages"][i]["mean_max_horizontal_m"].as_f64().unwrap();
    for (i, peer) in [(0, 4.3), (1, 37.0)] {
        assert!((mean_max(i) / peer - 1.0).abs() < 0.2, "outage {i}: {:.2} m against the peer's {peer} m", mean_max(i));
    }
}

/// `gins peer export` writes the drive in the peer's input formats: a line per IMU sample as gins
/// reads it (55 128: the 54 858 rows less the first, whose interval is unknown, and the 1138
/// repeats, and the 1409 samples the logger never read, restored), the 2189 RTK-fixed epochs, and per outage length the epochs outside its windows
/// (4 Hz × L s × windows withheld: 240, 720, 1200). `gins peer score` scores a navigation result
/// as gins's are: the RTK track itself as the IMU's, level and heading north, puts the antenna
/// 5 cm west of it (the lever arm (0, −0.05, 0) m), so every window's maximum and the RMS with
/// GNSS are 5 cm; a malformed line is refused with its file and line.
#[test]
fn replay_exports_the_drive_for_the_peer_and_scores_its_result() {
    let dir = scratch_dir("kfgins");
    let root = env!("CARGO_MANIFEST_DIR");
    let peer = |step: &str, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_gins")).current_dir(root).args(["peer", step, "--config", "config/datasets/rtklib-drive.toml"]).args(extra).output().unwrap()
    };
    let out = peer("export", &["--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap().lines().map(str::to_owned).collect::<Vec<_>>();
    let imu = lines("imu.txt");
    assert_eq!(imu.len(), 55_128);
    assert_eq!(imu[0].split_whitespace().count(), 7);
    let gnss = lines("gnss.txt");
    assert_eq!(gnss.len(), 2189);
    for (l, withheld) in [(10, 240), (30, 720), (60, 1200)] {
        assert_eq!(lines(&format!("gnss_{l}s.txt")).len(), 2189 - withheld, "{l} s");
    }
    let nav: String = gnss
        .iter()
        .map(|g| {
            let v: Vec<&str> = g.split_whitespace().collect();
            format!("0 {} {} {} {} 0 0 0 0 0 0\n", v[0], v[1], v[2], v[3])
        })
        .collect();
    std::fs::write(dir.join("track.nav"), nav).unwrap();
    let track = format!("60={}", dir.join("track.nav").display());
    let all = format!("0={}", dir.join("track.nav").display());
    let out = peer("score", &[&track, &all, "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let windows = v["outages"][0]["windows"].as_array().unwrap();
    assert_eq!(windows.len(), 5);
    for w in windows {
        assert!((w["max_horizontal_m"].as_f64().unwrap() - 0.05).abs() < 1e-4, "{w}");
        // KF-GINS's result carries no σ: none is made up.
        assert!(w["max_normalized_horizontal"].is_null() && w["predicted_sigma_horizontal_m"].is_null(), "{w}");
    }
    assert!(v["outages"][0]["inside_3_sigma"].is_null(), "{v}");
    assert!((v["rms_horizontal_m_with_gnss"].as_f64().unwrap() - 0.05).abs() < 1e-4, "{v}");
    std::fs::write(dir.join("bad.nav"), "0 243300 40.1 -105.1 1600 0 0 0 0 0 0\n0 243300.25 40.1 x 1600 0 0 0 0 0 0\n").unwrap();
    let out = peer("score", &[&format!("60={}", dir.join("bad.nav").display())]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.nav:2") && err.contains("expected 11 numbers"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `gins dataset time-offset` dates the drive's IMU from its turn rates. On its
/// stamps as they are, the offsets of its 60 s segments drift by the 291.7 ppm the stamps are
/// stretched against the IMU's own counter (found within 3σ, σ under 50 ppm); with that drift
/// taken out as the dataset does, none is left (within 3σ), the offset is about −0.11 s (the
/// source's −0.125 s on the counter) to a few ms, and the dataset's `imu_time_offset_s` agrees
/// with it within 2σ.
#[test]
fn replay_dates_the_drive_imu_and_its_clock_drift_from_its_turn_rates() {
    let root = env!("CARGO_MANIFEST_DIR");
    let date = |config: &std::path::Path| {
        let out = Command::new(env!("CARGO_BIN_EXE_gins")).current_dir(root).args(["dataset", "time-offset", "--json", "--config"]).arg(config).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let v = date(std::path::Path::new("config/datasets/rtklib-drive.toml"));
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    let (offset, sigma) = (f(&v, "offset_s"), f(&v, "sigma_s"));
    assert!((-0.16..=-0.08).contains(&offset) && sigma < 0.01, "{v}");
    assert!((f(&v, "configured_offset_s") - offset).abs() < 2.0 * sigma, "{v}");
    assert!(f(&v, "rms_turn_rate_difference_rad_per_s") < f(&v, "rms_turn_rate_difference_at_zero_rad_per_s"), "{v}");
    let configured = f(&v, "configured_clock_drift_ppm");
    assert_eq!(configured, 291.7);
    let left = &v["clock"];
    assert!(f(left, "drift_beyond_configured_ppm").abs() < 3.0 * f(left, "sigma_drift_ppm") && f(left, "sigma_drift_ppm") < 50.0, "{v}");

    let dir = scratch_dir("clock-drift");
    let stamps = dir.join("drive-stamps-as-they-are.toml");
    let base = std::fs::read_to_string(format!("{root}/config/datasets/rtklib-drive.toml")).unwrap();
    assert!(base.contains("imu_clock_drift_ppm = 291.7\n"));
    std::fs::write(&stamps, base.replace("imu_clock_drift_ppm = 291.7\n", "").replace("\"data/", &format!("\"{root}/data/"))).unwrap();
    let raw = date(&stamps);
    std::fs::remove_dir_all(&dir).unwrap();
    let found = &raw["clock"];
    assert!((f(found, "drift_beyond_configured_ppm") - configured).abs() < 3.0 * f(found, "sigma_drift_ppm") && f(found, "sigma_drift_ppm") < 50.0, "{raw}");
    assert!(found["segments"].as_array().unwrap().len() >= 5, "{raw}");
}

/// `gins replay --outages none --solution FILE`: one pass, one line per IMU sample once
/// navigating, every line with the header's columns, numbers that parse, the walk's position
/// (Boulder, ~40.0° N 105.1° W per its RTK file) and positive σ.
#[test]
fn replay_writes_the_solution_at_imu_rate() {
    let dir = scratch_dir("solution");
    let file = dir.join("walk.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_gins"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["replay", "--config", "config/datasets/rtklib-walk.toml", "--outages", "none", "--json", "--solution"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["outages"].as_array().unwrap().is_empty());
    let single = &v["pass_without_outages"];
    let samples = single["imu_samples"].as_u64().unwrap();
    let written = single["solution_lines"].as_u64().unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 43, "t, 9 navigation, 12 sensor-error and 21 σ columns");
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect()).collect();
    assert_eq!(rows.len() as u64, written);
    // All but the alignment's rest period (its length is set in the dataset file).
    assert!(written > samples / 2 && written < samples, "{written} of {samples}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for r in &rows {
        assert_eq!(r.len(), header.len());
        assert!((r[col("lat_deg")] - 40.0).abs() < 0.2 && (r[col("lon_deg")] + 105.1).abs() < 0.2, "{r:?}");
        assert!(header.iter().zip(r).filter(|(h, _)| h.starts_with("sigma_")).all(|(_, s)| *s > 0.0), "{r:?}");
    }
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]), "time increases");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The walk's IMU file rewritten as KF-GINS increments (Δθ, Δv) and as raw rates in g, °/s and
/// milliseconds (whitespace-separated): `gins replay` reads each through its dataset keys
/// (`imu_layout`, `imu_units`) and scores exactly what it scores from the SI rates.
#[test]
fn replay_reads_increments_and_raw_units_as_the_si_rates() {
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = scratch_dir("formats");
    let si = std::fs::read_to_string(format!("{root}/data/rtklib-walk/imu_1730_gpst_si.csv")).unwrap();
    let rows: Vec<Vec<f64>> = si
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .filter_map(|l| l.split(',').map(|x| x.trim().parse::<f64>().ok()).collect::<Option<Vec<f64>>>())
        .filter(|r| r.len() == 7)
        .collect();
    let (g, deg) = (9.80665, std::f64::consts::PI / 180.0);
    let mut raw = String::from("# t_ms ax_g ay_g az_g gx_dps gy_dps gz_dps\n");
    let mut inc = String::from("# t_s dtheta_xyz_rad dv_xyz_m_per_s\n");
    for (k, r) in rows.iter().enumerate() {
        raw += &format!("{} {} {} {} {} {} {}\n", r[0] * 1e3, r[1] / g, r[2] / g, r[3] / g, r[4] / deg, r[5] / deg, r[6] / deg);
        // The rate of row k held over (t_{k-1}, t_k], as the rates reader integrates it.
        let dt = if k == 0 { 0.0 } else { r[0] - rows[k - 1][0] };
        inc += &format!("{},{},{},{},{},{},{}\n", r[0], r[4] * dt, r[5] * dt, r[6] * dt, r[1] * dt, r[2] * dt, r[3] * dt);
    }
    std::fs::write(dir.join("raw.txt"), raw).unwrap();
    std::fs::write(dir.join("inc.txt"), inc).unwrap();
    // The three files hold the same rows: read as logged (an increments file cannot be put on
    // the sensor's clock, as the next test checks) and on the stamps as they are (increments
    // made from the stamps' intervals are not those of a drift-corrected clock).
    let base = std::fs::read_to_string(format!("{root}/config/datasets/rtklib-walk.toml")).unwrap().replace("imu_clock = \"polled\"", "imu_clock = \"as_logged\"");
    assert!(base.contains("imu_clock_drift_ppm = 141.5\n"));
    let base = base.replace("imu_clock_drift_ppm = 141.5\n", "");
    let run = |imu_line: String| {
        let text = base.replace("imu = \"data/rtklib-walk/imu_1730_gpst_si.csv\"", &imu_line);
        let config = dir.join(format!("walk-{}.toml", imu_line.len()));
        std::fs::write(&config, text).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_gins")).current_dir(root).args(["replay", "--json", "--config"]).arg(&config).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let figures: Vec<f64> = v["outages"].as_array().unwrap().iter().map(|o| o["mean_max_horizontal_m"].as_f64().unwrap()).collect();
        (figures, v["rms_horizontal_m_with_gnss"].as_f64().unwrap(), v["imu_samples"].as_u64().unwrap())
    };
    let reference = run(format!("imu = \"{root}/data/rtklib-walk/imu_1730_gpst_si.csv\""));
    let increments = run(format!("imu = \"{}\"\nimu_layout = \"increments\"", dir.join("inc.txt").display()));
    let raw = run(format!("imu = \"{}\"\nimu_units = {{ time_to_s = 0.001, accel_to_si = {g}, gyro_to_si = {deg} }}", dir.join("raw.txt").display()));
    assert!(!reference.0.is_empty() && reference.2 > 10_000, "{reference:?}");
    for other in [&increments, &raw] {
        assert_eq!(other.2, reference.2, "same samples");
        for (a, b) in other.0.iter().zip(&reference.0).chain([(&other.1, &reference.1)]) {
            assert!((a - b).abs() < 1e-3 * b.abs().max(0.01), "{other:?} against {reference:?}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The walk's logger reads its sensor faster than the sensor samples: with the dataset's
/// `imu_clock = "polled"` the repeated rows are dropped and counted (6958 of 20455: a sensor of
/// 100.5 Hz read at ~152 Hz, so about a third), and a clock that cannot apply — increments,
/// which carry their own intervals — is refused with an error that names the setting.
#[test]
fn replay_drops_the_rows_a_polled_sensor_repeats() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO_BIN_EXE_gins"))
        .current_dir(root)
        .args(["replay", "--config", "config/datasets/rtklib-walk.toml", "--outages", "none", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let single = &v["pass_without_outages"];
    let (repeated, samples) = (single["imu_repeated_rows"].as_u64().unwrap(), single["imu_samples"].as_u64().unwrap());
    assert_eq!(repeated, 6958, "{single}");
    assert!(samples + repeated <= 20_455 && samples > 13_000, "{single}");
    let dir = scratch_dir("polled");
    let config = dir.join("walk-increments.toml");
    let base = std::fs::read_to_string(format!("{root}/config/datasets/rtklib-walk.toml")).unwrap();
    std::fs::write(&config, base.replace("imu_clock = \"polled\"", "imu_clock = \"polled\"\nimu_layout = \"increments\"")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_gins")).current_dir(root).args(["replay", "--config"]).arg(&config).output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("imu_clock") && stderr.contains("increments"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `gins dataset attitude-drift --stretch-s 20` on the drive: the free strapdown, restarted from the aided
/// solution every 20 s, drifts from it by some tenths of a degree in roll and pitch — less in
/// pitch with the rows on the sensor's clock than as logged (0.65° RMS against 0.98° when
/// measured), and less again with the samples the logger never read restored on the sensor's
/// grid (0.31°), which is why the dataset reads them so.
#[test]
fn the_drive_drifts_less_on_the_sensors_clock_and_least_on_its_grid() {
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = scratch_dir("drift");
    let base = std::fs::read_to_string(format!("{root}/config/datasets/rtklib-drive.toml")).unwrap();
    assert!(base.contains("imu_clock = \"sensor_grid\""));
    let drift = |clock: &str| {
        let config = dir.join(format!("drive-{clock}.toml"));
        std::fs::write(&config, base.replace("imu_clock = \"sensor_grid\"", &format!("imu_clock = \"{clock}\"")).replace("\"data/", &format!("\"{root}/data/"))).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_gins")).current_dir(root).args(["dataset", "attitude-drift", "--stretch-s", "20", "--json", "--config"]).arg(&config).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let (grid, polled, as_logged) = (drift("sensor_grid"), drift("polled"), drift("as_logged"));
    std::fs::remove_dir_all(&dir).unwrap();
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    assert!(f(&grid, "stretches") >= 20.0, "{grid}");
    for v in [&grid, &polled, &as_logged] {
        assert!(f(v, "rms_roll_deg") > 0.05 && f(v, "rms_roll_deg") < 2.0 && f(v, "rms_pitch_deg") > 0.05 && f(v, "rms_pitch_deg") < 2.0, "{v}");
    }
    assert!(f(&polled, "rms_pitch_deg") < 0.85 * f(&as_logged, "rms_pitch_deg"), "{polled} against {as_logged}");
    assert!(f(&grid, "rms_pitch_deg") < 0.7 * f(&polled, "rms_pitch_deg"), "{grid} against {polled}");
    assert!(f(&grid, "rms_roll_deg") < f(&polled, "rms_roll_deg"), "{grid} against {polled}");
}

/// The ground mode on the recorded drive, whose stops and non-holonomic constraint bound the
/// error growth: better than the general mode at every outage length, 60 s outages under 20 m
/// (the bar the peer filters are measured against), and at least 90 % of the windows inside
/// 3σ at each epoch.
#[test]
fn ground_mode_on_the_drive_bridges_better_than_general() {
    let run = |mode: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_gins"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["replay", "--config", "config/datasets/rtklib-drive.toml", "--json", "--mode", mode])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        outage_figures(&serde_json::from_slice(&out.stdout).unwrap())
    };
    let ((ground, inside, windows), (general, _, _)) = (run("ground"), run("general"));
    assert!(ground[0] < 1.5 && ground[1] < 7.0 && ground[2] < 20.0, "{ground:?}");
    assert!(inside as f64 >= 0.9 * windows as f64, "{inside} of {windows} windows inside 3σ");
    assert!(ground.iter().zip(&general).all(|(a, b)| a < b), "{ground:?} vs {general:?}");
}

/// The drive's `sensor_to_body` as its rows, and the same turned by `yaw_deg`, `pitch_deg`
/// (C_bs ← R_z(ψ) R_y(θ) C_bs: the body the mount is measured to, turned), written into a copy
/// of the dataset file (paths made absolute) in `dir`.
/// The drive's dataset file with each `(from, to)` replaced (every `from` must be there), its
/// data paths made absolute, written into `dir` as `name`.
fn drive_config_with(dir: &std::path::Path, name: &str, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut text = std::fs::read_to_string(format!("{root}/config/datasets/rtklib-drive.toml")).unwrap().replace("\"data/", &format!("\"{root}/data/"));
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} is not in the drive's file");
        text = text.replace(from, to);
    }
    let config = dir.join(name);
    std::fs::write(&config, text).unwrap();
    config
}

fn drive_with_mount_turned(dir: &std::path::Path, yaw_deg: f64, pitch_deg: f64) -> std::path::PathBuf {
    let root = env!("CARGO_MANIFEST_DIR");
    let base = std::fs::read_to_string(format!("{root}/config/datasets/rtklib-drive.toml")).unwrap();
    let (start, end) = (base.find("sensor_to_body = [[").unwrap(), base.find("]]\n").unwrap() + 2);
    let parsed: toml::Table = toml::from_str(&base[start..end]).unwrap();
    let rows: Vec<Vec<f64>> = parsed["sensor_to_body"].as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|x| x.as_float().unwrap()).collect()).collect();
    let c_bs = gins_fusion::Mat3::from_fn(|i, j| rows[i][j]);
    let turn = gins_fusion::attitude::Euler::from_deg(yaw_deg, pitch_deg, 0.0).to_c_nb();
    let turned = turn * c_bs;
    let text = format!("sensor_to_body = [{}]", (0..3).map(|i| format!("[{:.12}, {:.12}, {:.12}]", turned[(i, 0)], turned[(i, 1)], turned[(i, 2)])).collect::<Vec<_>>().join(", "));
    let config = dir.join(format!("drive-mount-{yaw_deg}-{pitch_deg}.toml"));
    std::fs::write(&config, format!("{}{}{}", &base[..start], text, &base[end..]).replace("\"data/", &format!("\"{root}/data/"))).unwrap();
    config
}

/// A replay report's outage figures: each length's mean max horizontal error (m), and the
/// windows inside 3σ of all of them.
fn outage_figures(v: &serde_json::Value) -> (Vec<f64>, usize, usize) {
    let outages = v["outages"].as_array().unwrap();
    let inside: u64 = outages.iter().map(|o| o["inside_3_sigma"].as_u64().unwrap()).sum();
    let windows: usize = outages.iter().map(|o| o["windows"].as_array().unwrap().len()).sum();
    (outages.iter().map(|o| o["mean_max_horizontal_m"].as_f64().unwrap()).collect(), inside as usize, windows)
}

/// A replay's JSON report.
fn replay_json(config: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_gins")).current_dir(env!("CARGO_MANIFEST_DIR")).args(["replay", "--json", "--config"]).arg(config).args(args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A mount measured no better than a few degrees: the drive's `sensor_to_body` turned by
/// (yaw +3°, pitch +2°) and by (−3°, −2°), in ground mode. The filter estimates the mounting
/// the non-holonomic constraint sees (`gins_fusion::nav::installation`): by the end of the
/// drive its pitch and yaw differ from the unturned run's by the turn, within 0.5°; every
/// window is inside 3σ; each outage length's mean max error is within 25 % of the unturned
/// run's. Taken as white noise at every sample, as before, the (+3°, +2°) mount left 2 of 6
/// windows outside 3σ at 10 s.
#[test]
fn a_mount_turned_by_degrees_is_learnt_and_ground_mode_stays_honest() {
    let dir = scratch_dir("mount");
    let figures = |v: &serde_json::Value| {
        let (means, inside, windows) = outage_figures(v);
        let m = &v["pass_without_outages"]["installation"]["mounting_deg"];
        (means, inside, windows, [m[1].as_f64().unwrap(), m[2].as_f64().unwrap()])
    };
    let (plain, _, _, plain_mount) = figures(&replay_json(&drive_with_mount_turned(&dir, 0.0, 0.0), &["--mode", "ground"]));
    for (yaw, pitch) in [(3.0, 2.0), (-3.0, -2.0)] {
        let (means, inside, windows, mount) = figures(&replay_json(&drive_with_mount_turned(&dir, yaw, pitch), &["--mode", "ground"]));
        println!("turned by yaw {yaw}°, pitch {pitch}°: {means:?} m ({plain:?} unturned), {inside}/{windows} inside 3σ, mounting pitch/yaw {mount:?}° ({plain_mount:?}° unturned)");
        assert_eq!(inside, windows, "turned by ({yaw}, {pitch})");
        assert!(means.iter().zip(&plain).all(|(a, b)| *a <= 1.25 * b), "{means:?} against {plain:?}");
        assert!((mount[0] - plain_mount[0] - pitch).abs() < 0.5 && (mount[1] - plain_mount[1] - yaw).abs() < 0.5, "{mount:?} against {plain_mount:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// GNSS stamps late or early by a tenth of a second (the IMU's offset moved by ∓0.1 s), the
/// receiver's σ as reported (`sigma_scale = 1`): the filter's time-tag state
/// (`gins_fusion::nav::installation`) finds the shift on top of the recording's own offset,
/// within 20 ms, from the drive's accelerations and turns, and every window stays inside 3σ. Taken as zero, as before, a 0.1 s shift left the 60 s windows
/// outside 3σ with the receiver's σ as reported.
#[test]
fn shifted_gnss_stamps_are_found_by_the_time_tag_state() {
    let dir = scratch_dir("time-tag");
    let run = |shift_s: f64| {
        let offset = format!("imu_time_offset_s = {}\n", -0.111 - shift_s);
        let config = drive_config_with(&dir, &format!("drive-shift-{shift_s}.toml"), &[("imu_time_offset_s = -0.111\n", &offset), ("sigma_scale = 3\n", "sigma_scale = 1\n")]);
        let v = replay_json(&config, &[]);
        let (_, inside, windows) = outage_figures(&v);
        let i = &v["pass_without_outages"]["installation"];
        (i["gnss_time_offset_s"].as_f64().unwrap(), i["gnss_time_offset_sigma_s"].as_f64().unwrap(), inside, windows)
    };
    let (own, own_sigma, inside, windows) = run(0.0);
    assert!(own.abs() < 0.05 && own_sigma < 0.01 && inside == windows, "the recording's own offset {own} ± {own_sigma} s, {inside}/{windows}");
    for shift in [-0.1, 0.1] {
        let (tau, sigma, inside, windows) = run(shift);
        println!("stamps shifted by {shift} s: time tag {tau:.4} ± {sigma:.4} s (unshifted {own:.4}), {inside}/{windows} inside 3σ");
        assert!((tau - own - shift).abs() < 0.02, "shifted by {shift}: found {tau} against {own} unshifted");
        assert_eq!(inside, windows, "shifted by {shift}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The Python that has the test clients (tests/python-clients.sh), else the one on the PATH.
fn python3() -> std::path::PathBuf {
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python3");
    if venv.exists() { venv } else { "python3".into() }
}

/// examples/mcap_summary.py (the reference `mcap` reader) on a file: its summary, and the
/// messages of `dump`.
fn mcap_summary(path: &std::path::Path, dump: &[&str]) -> (serde_json::Value, Vec<serde_json::Value>) {
    let mut args = vec![concat!(env!("CARGO_MANIFEST_DIR"), "/examples/mcap_summary.py").to_string(), path.display().to_string()];
    for t in dump {
        args.push(format!("--dump={t}"));
    }
    let out = Command::new(python3()).args(&args).output().expect("the python3 of .venv/ runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut lines = String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect::<Vec<serde_json::Value>>().into_iter();
    (lines.next().unwrap(), lines.collect())
}

/// A channel's message count in a summary.
fn mcap_count(summary: &serde_json::Value, topic: &str) -> u64 {
    summary["channels"].as_array().unwrap().iter().find(|c| c["topic"] == topic).unwrap_or_else(|| panic!("no {topic} in {summary}"))["messages"].as_u64().unwrap()
}

/// `gins replay --mcap` read by the reference Python reader: chunked and LZ4-compressed, with
/// Foxglove's schemas; at every IMU sample the solution channel is the solution CSV line for
/// line; with the drive's outages, the withheld fixes and the windows are channels of their
/// own, and every withheld fix lies in a window the replay scored.
#[test]
fn replay_writes_mcap_that_the_reference_reader_reads_as_the_csv() {
    let dir = scratch_dir("mcap");
    let (csv, mcap, outages_mcap) = (dir.join("s.csv"), dir.join("s.mcap"), dir.join("o.mcap"));
    let out = gins(&["replay", "--config", "config/datasets/rtklib-drive.toml", "--outages", "none", "--solution", csv.to_str().unwrap(), "--mcap", mcap.to_str().unwrap(), "--mcap-rate-hz", "1000"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (summary, solution) = mcap_summary(&mcap, &["/gins/solution"]);
    assert_eq!(summary["compression"], serde_json::json!(["lz4"]));
    assert!(summary["chunks"].as_u64().unwrap() > 1, "chunked: {summary}");
    let schema = |t: &str| summary["channels"].as_array().unwrap().iter().find(|c| c["topic"] == t).unwrap()["schema"].clone();
    assert_eq!((schema("/gins/solution"), schema("/tf"), schema("/gins/state")), (serde_json::json!("foxglove.LocationFix"), serde_json::json!("foxglove.FrameTransform"), serde_json::json!("gins.state/3")));
    let rows: Vec<Vec<f64>> = std::fs::read_to_string(&csv).unwrap().lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(solution.len(), rows.len(), "one solution message per CSV line");
    assert_eq!((mcap_count(&summary, "/tf"), mcap_count(&summary, "/gins/state")), (rows.len() as u64, rows.len() as u64));
    assert!(mcap_count(&summary, "/gins/gnss") > 2000 && mcap_count(&summary, "/gins/withheld") == 0);
    for (m, row) in solution.iter().zip(&rows) {
        // Log time in Unix ns; the CSV's in GPS seconds of week 2374 (GPS − UTC = 18 s).
        let tow = (m["log_time_ns"].as_u64().unwrap() as f64 * 1e-9) - (315_964_800.0 - 18.0 + 2374.0 * 604_800.0);
        let fix = &m["message"];
        assert!((tow - row[0]).abs() < 1e-4, "time {tow} against {}", row[0]);
        assert!((fix["latitude"].as_f64().unwrap() - row[1]).abs() < 1e-9 && (fix["longitude"].as_f64().unwrap() - row[2]).abs() < 1e-9, "{fix} against {row:?}");
        assert!((fix["altitude"].as_f64().unwrap() - row[3]).abs() < 1e-4);
        // ENU covariance: east's variance is the CSV's σ_E², north's σ_N².
        let c = fix["position_covariance"].as_array().unwrap();
        assert!((c[0].as_f64().unwrap().sqrt() - row[23]).abs() < 1e-4 && (c[4].as_f64().unwrap().sqrt() - row[22]).abs() < 1e-4);
    }
    // The drive's own outage schedule: the longest windows' pass.
    let out = gins(&["replay", "--config", "config/datasets/rtklib-drive.toml", "--json", "--mcap", outages_mcap.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let longest = report["outages"].as_array().unwrap().last().unwrap();
    let windows: Vec<(f64, f64)> = longest["windows"].as_array().unwrap().iter().map(|w| (w["start_s"].as_f64().unwrap(), longest["duration_s"].as_f64().unwrap())).collect();
    let (summary, messages) = mcap_summary(&outages_mcap, &["/gins/withheld", "/gins/outage"]);
    let withheld: Vec<&serde_json::Value> = messages.iter().filter(|m| m["topic"] == "/gins/withheld").collect();
    let records: Vec<&serde_json::Value> = messages.iter().filter(|m| m["topic"] == "/gins/outage").collect();
    assert!(withheld.len() > 500, "{summary}");
    let epoch = 315_964_800.0 - 18.0 + 2374.0 * 604_800.0;
    for m in &withheld {
        let tow = m["log_time_ns"].as_u64().unwrap() as f64 * 1e-9 - epoch;
        assert!(windows.iter().any(|&(s, d)| tow >= s - 1e-3 && tow < s + d + 1e-3), "a withheld fix at {tow} outside every window");
    }
    let summaries: Vec<&serde_json::Value> = records.iter().copied().filter(|m| m["message"]["kind"] == "window").collect();
    assert_eq!(summaries.len(), windows.len());
    for (m, w) in summaries.iter().zip(longest["windows"].as_array().unwrap()) {
        assert_eq!(m["message"]["score"], *w, "the window as the report scores it");
    }
    let scored: u64 = longest["windows"].as_array().unwrap().iter().map(|w| w["epochs"].as_u64().unwrap()).sum();
    assert_eq!(records.iter().filter(|m| m["message"]["kind"] == "fix").count() as u64, scored, "every scored fix recorded");
    std::fs::remove_dir_all(&dir).ok();
}

/// `gins sim --mcap` records its first run: the solution and the truth at the same instants,
/// the fixes, and each outage window's score as the report gives it.
#[test]
fn sim_records_its_first_run_to_mcap() {
    let dir = scratch_dir("sim-mcap");
    let path = dir.join("sim.mcap");
    let out = gins(&["sim", "--runs", "2", "--json", "--mcap", path.to_str().unwrap(), "--mcap-rate-hz", "5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (summary, messages) = mcap_summary(&path, &["/gins/solution", "/gins/truth", "/gins/outage"]);
    let times = |topic: &str| -> Vec<u64> { messages.iter().filter(|m| m["topic"] == topic).map(|m| m["log_time_ns"].as_u64().unwrap()).collect() };
    let solution = times("/gins/solution");
    assert!(solution.len() > 1000, "{summary}");
    assert_eq!(solution, times("/gins/truth"), "the truth at every solution instant");
    // 5 Hz of simulated time.
    let span_s = (solution.last().unwrap() - solution[0]) as f64 * 1e-9;
    assert!(((solution.len() - 1) as f64 / span_s - 5.0).abs() < 0.05, "{} in {span_s} s", solution.len());
    assert!(mcap_count(&summary, "/gins/gnss") > 1000);
    let windows: Vec<&serde_json::Value> = messages.iter().filter(|m| m["topic"] == "/gins/outage").map(|m| &m["message"]).collect();
    assert!(!windows.is_empty());
    assert!(windows.iter().all(|w| w["kind"] == "window" && w["score"]["max_horizontal_m"].as_f64().unwrap() > 0.0), "{windows:?}");
    std::fs::remove_dir_all(&dir).ok();
}
