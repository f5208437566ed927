//! `kmpc simulate` as a user runs it: the built binary on files in a temporary directory.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const HEADER: &str = "t,x,y,r,V,psi,U,alpha_f,alpha_r,Fyf,Fyr,Fzf,Fzr";

/// A temporary directory holding the control file `controls.csv` with `text`.
struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new(text: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("controls.csv"), text).unwrap();
        Self { dir }
    }

    fn controls(&self) -> PathBuf {
        self.dir.path().join("controls.csv")
    }

    fn out(&self) -> PathBuf {
        self.dir.path().join("out.csv")
    }

    /// Runs `kmpc simulate --controls controls.csv --out out.csv` plus `extra`.
    fn run(&self, extra: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_kmpc"))
            .arg("simulate")
            .arg("--controls")
            .arg(self.controls())
            .arg("--out")
            .arg(self.out())
            .args(extra)
            .output()
            .unwrap()
    }

    /// Names in the directory, sorted.
    fn files(&self) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(self.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    /// Runs with `extra`, expects a failure whose message contains every one of `needles`, and
    /// checks that nothing but the control file is left in the directory.
    fn refused(&self, extra: &[&str], needles: &[&str]) -> String {
        let out = self.run(extra);
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(!out.status.success(), "accepted; stderr: {stderr}");
        for needle in needles {
            assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
        }
        assert_eq!(
            self.files(),
            vec!["controls.csv"],
            "left behind after: {stderr}"
        );
        stderr
    }
}

fn parse(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

const GOOD: &str = "t,a_x,delta_f\n0.0,0.0,0.0\n0.5,-1.0,0.03\n1.3,-1.0,-0.03\n2.1,0.0,0.0\n";

#[test]
fn good_run_writes_header_and_rows_every_sample_dt() {
    let case = Case::new(GOOD);
    let out = case.run(&["--u0", "20", "--t-end", "3", "--sample-dt", "0.05"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("wrote 61 samples"));
    let (header, rows) = parse(&case.out());
    assert_eq!(header, HEADER);
    assert_eq!(rows.len(), 61);
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), 13);
        assert!(
            (row[0] - k as f64 * 0.05).abs() < 1e-9,
            "row {k}: t = {}",
            row[0]
        );
        assert!(row.iter().all(|v| v.is_finite()));
    }
    // Initial state, then the lane change moves the car left and back; braking for 1.6 s at
    // -1 m/s^2 leaves U = 18.4 m/s.
    assert_eq!(&rows[0][1..7], &[0.0, 0.0, 0.0, 0.0, 0.0, 20.0]);
    assert!(rows.iter().any(|r| r[2] > 0.3), "never moved left");
    assert!((rows[60][6] - 18.4).abs() < 1e-9, "U = {}", rows[60][6]);
    // Static loads at t = 0 under zero control.
    assert_eq!((rows[0][11], rows[0][12]), (13680.0, 12696.0));
    assert_eq!(case.files(), vec!["controls.csv", "out.csv"]);
}

#[test]
fn defaults_sample_every_10_ms_to_7_s_and_tire_option_switches_the_model() {
    let case = Case::new(GOOD);
    assert!(case.run(&[]).status.success());
    let (_, ntf) = parse(&case.out());
    assert_eq!(ntf.len(), 701);
    assert!((ntf[1][0] - 0.01).abs() < 1e-12 && (ntf[700][0] - 7.0).abs() < 1e-9);
    assert!(case.run(&["--tire", "ltf"]).status.success());
    let (_, ltf) = parse(&case.out());
    assert_eq!(ltf.len(), 701);
    // Linear tires have no offsets: zero force at zero slip.
    assert_eq!(ltf[0][9], 0.0);
    assert!(ntf[0][9] < -200.0);
}

#[test]
fn initial_state_options_are_used() {
    let case = Case::new("t,a_x,delta_f\n0,0,0\n");
    let args = [
        "--u0", "15", "--x0", "1", "--y0", "2", "--psi0", "0.1", "--v0", "0.2", "--r0", "0.05",
    ];
    assert!(case
        .run(&[&args[..], &["--t-end", "0.1"]].concat())
        .status
        .success());
    let (_, rows) = parse(&case.out());
    assert_eq!(&rows[0][1..7], &[1.0, 2.0, 0.05, 0.2, 0.1, 15.0]);
}

#[test]
fn off_grid_switch_time_is_honoured() {
    // Braking from t = 0.2345 s, between 1 ms grid points: U(1) = 20 - 2 (1 - 0.2345) exactly.
    let case = Case::new("t,a_x,delta_f\n0,0,0\n0.2345,-2,0\n");
    assert!(case.run(&["--t-end", "1"]).status.success());
    let (_, rows) = parse(&case.out());
    let u_end = rows.last().unwrap()[6];
    assert!(
        (u_end - (20.0 - 2.0 * (1.0 - 0.2345))).abs() < 1e-9,
        "U = {u_end}"
    );
}

#[test]
fn missing_column_is_refused() {
    Case::new("t,a_x\n0,0\n").refused(&[], &["controls.csv:1:", "missing column `delta_f`"]);
    Case::new("t,a_x,delta_f,extra\n0,0,0,0\n")
        .refused(&[], &["controls.csv:1:", "unknown column `extra`"]);
}

#[test]
fn non_number_is_refused() {
    Case::new("t,a_x,delta_f\n0,0,0\n0.5,abc,0\n").refused(
        &[],
        &["controls.csv:3:", "column `a_x`", "`abc` is not a number"],
    );
    Case::new("t,a_x,delta_f\n0,0,0\n0.5,0\n").refused(&[], &["controls.csv"]);
}

#[test]
fn nan_is_refused() {
    Case::new("t,a_x,delta_f\n0,0,0\n0.5,0,NaN\n")
        .refused(&[], &["controls.csv:3:", "delta_f is not a finite number"]);
    Case::new("t,a_x,delta_f\n0,0,0\ninf,0,0\n")
        .refused(&[], &["controls.csv:3:", "t is not a finite number"]);
}

#[test]
fn time_not_increasing_is_refused() {
    Case::new("t,a_x,delta_f\n0,0,0\n1.0,0,0.01\n0.5,0,0\n").refused(
        &[],
        &[
            "controls.csv:4:",
            "time 0.5 s is not after the previous time 1 s",
        ],
    );
    Case::new("t,a_x,delta_f\n0,0,0\n0,0,0.01\n").refused(&[], &["controls.csv:3:", "not after"]);
}

#[test]
fn first_row_not_at_zero_is_refused() {
    Case::new("t,a_x,delta_f\n0.1,0,0\n").refused(&[], &["controls.csv:2:", "must start at t = 0"]);
}

#[test]
fn steering_outside_the_limit_is_refused() {
    Case::new("t,a_x,delta_f\n0,0,0\n1.0,0,0.6\n").refused(
        &[],
        &[
            "controls.csv:3:",
            "at t = 1 s",
            "delta_f = 0.6 rad is outside the steering limit",
        ],
    );
}

#[test]
fn acceleration_outside_the_limits_is_refused() {
    // a_x,min(20 m/s) is about -4.5 m/s^2, a_x,max about 0.98 m/s^2.
    Case::new("t,a_x,delta_f\n0,-6,0\n").refused(
        &[],
        &["controls.csv:2:", "a_x = -6 m/s^2 is outside the limits"],
    );
    Case::new("t,a_x,delta_f\n0,0,0\n0.3,1.5,0\n").refused(
        &["--u0", "20"],
        &["controls.csv:3:", "a_x = 1.5 m/s^2", "U = 20.000 m/s"],
    );
}

#[test]
fn bad_tire_is_refused() {
    Case::new(GOOD).refused(&["--tire", "magic"], &["magic", "ntf", "ltf"]);
}

#[test]
fn bad_options_are_refused() {
    Case::new(GOOD).refused(&["--sample-dt", "0.0015"], &["sample period"]);
    Case::new(GOOD).refused(&["--u0", "0"], &["--u0"]);
    Case::new(GOOD).refused(
        &["--params", "/nonexistent/p.toml"],
        &["/nonexistent/p.toml"],
    );
}

#[test]
fn missing_control_file_is_refused() {
    let case = Case::new(GOOD);
    fs::remove_file(case.controls()).unwrap();
    let out = case.run(&[]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("controls.csv"));
    assert!(case.files().is_empty());
}

#[test]
fn existing_output_is_not_clobbered_on_failure() {
    let case = Case::new("t,a_x,delta_f\n0,0,0\n0.5,0,0.9\n");
    fs::write(case.out(), "precious\n").unwrap();
    let out = case.run(&[]);
    assert!(!out.status.success());
    assert_eq!(fs::read_to_string(case.out()).unwrap(), "precious\n");
    assert_eq!(case.files(), vec!["controls.csv", "out.csv"]);
    // A good run replaces it.
    fs::write(case.controls(), GOOD).unwrap();
    assert!(case.run(&[]).status.success());
    assert!(fs::read_to_string(case.out()).unwrap().starts_with(HEADER));
}

#[test]
fn shipped_example_runs() {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/lane-change.csv");
    let case = Case::new(&fs::read_to_string(example).unwrap());
    let out = case.run(&["--u0", "20"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (header, rows) = parse(&case.out());
    assert_eq!(header, HEADER);
    assert_eq!(rows.len(), 701);
}

#[test]
fn negative_initial_values_are_accepted_as_values() {
    // `--y0 -1` must be the value -1, not an unknown flag `-1`.
    let case = Case::new("t,a_x,delta_f\n0,0,0\n");
    let args = [
        "--y0", "-1", "--psi0", "-0.1", "--v0", "-0.2", "--r0", "-0.05", "--x0", "-3",
    ];
    let out = case.run(&[&args[..], &["--t-end", "0.1"]].concat());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (_, rows) = parse(&case.out());
    assert_eq!(&rows[0][1..7], &[-3.0, -1.0, -0.05, -0.2, -0.1, 20.0]);
    // A negative speed parses, then is refused by kmpc with a reason.
    Case::new("t,a_x,delta_f\n0,0,0\n").refused(&["--u0", "-5"], &["--u0 -5", "must be positive"]);
}

/// The shipped worst-case roll set.
fn worst_case() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/vehicle/params/hmmwv-roll-worst.toml")
}

#[test]
fn the_roll_plant_adds_roll_ltr_and_wheel_loads_consistent_with_its_forces() {
    // Issue #21: a step steer to the left at 20 m/s.
    let case = Case::new("t,a_x,delta_f\n0.0,0.0,0.0\n0.5,0.0,0.04\n");
    let worst = worst_case();
    let run = |extra: &[&str]| {
        let out = case.run(&[&["--t-end", "4"][..], extra].concat());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        parse(&case.out())
    };
    let (header, nominal) = run(&["--plant", "roll"]);
    assert_eq!(
        header,
        format!("{HEADER},phi,p,ltr_front,ltr_rear,Fz_fl,Fz_fr,Fz_rl,Fz_rr")
    );
    let last = nominal.last().unwrap();
    assert_eq!(last.len(), 21);
    // The body leans out of the left turn, the right wheels carry more, and every wheel load
    // adds up to its axle's.
    assert!(
        last[13] > 0.01 && last[15] > 0.1 && last[16] > 0.1,
        "{last:?}"
    );
    for row in &nominal {
        assert!(
            (row[17] + row[18] - row[11]).abs() < 1e-6
                && (row[19] + row[20] - row[12]).abs() < 1e-6
        );
        assert!(
            ((row[18] - row[17]) / row[11] - row[15]).abs() < 1e-9,
            "front LTR"
        );
    }
    // The worst case: VehicleModels.jl's rear wheel load from the written forces.
    let (_, worst) = run(&["--plant", "roll", "--params", worst.to_str().unwrap()]);
    for row in &worst {
        let rear_right = 0.5 * row[12] + 1076.0 * (row[9] + row[10]) / 2688.7;
        assert!(
            (row[20] - rear_right).abs() < 1e-6,
            "{} vs {rear_right}",
            row[20]
        );
        assert_eq!((row[13], row[14]), (0.0, 0.0), "no roll states");
    }
    // The planar plant has neither the columns nor the transfer, which changes the motion.
    let (header, planar) = run(&[]);
    assert_eq!(header, HEADER);
    let yaw = (planar.last().unwrap()[3], worst.last().unwrap()[3]);
    assert!((yaw.0 - yaw.1).abs() > 1e-4, "yaw rates {yaw:?}");
}

#[test]
fn the_roll_plant_needs_a_roll_section() {
    let case = Case::new(GOOD);
    let planar = case.dir.path().join("planar.toml");
    let text = fs::read_to_string(worst_case()).unwrap();
    fs::write(&planar, text.split("\n[roll]\n").next().unwrap()).unwrap();
    let args = ["--plant", "roll", "--params", planar.to_str().unwrap()];
    let out = case.run(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("no [roll] section"),
        "{stderr}"
    );
    assert!(!case.out().exists(), "nothing written");
}
