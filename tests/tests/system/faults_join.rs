//! Who may join a run (issue #7 item 5): while a pair runs, a second plant or controller of the
//! same run id is refused (one publisher per service: `IpcError::Occupied` naming the service),
//! and a controller of another run id never meets this run's plant (`PeerMissing` naming its run
//! id); neither does an injector (the chaos soak's third publisher) get in; the running pair is
//! not disturbed.

use kmpc_link::ipc::{
    ControllerEndpoint, InjectInto, Injector, IpcError, PlantEndpoint, Side, Wake,
};
use kmpc_plant::report::PlantReport;
use kmpc_tests::{pair_options, read_report, run_id, wait_for_lines, Proc};
use std::time::Duration;

fn start(bin: &str, name: &str, id: &str, dir: &std::path::Path, extra: &[&str]) -> Proc {
    let common = pair_options(id, dir);
    let mut args: Vec<&str> = common.iter().map(String::as_str).collect();
    args.extend(extra);
    Proc::start(bin, name, dir, &args)
}

#[test]
fn a_second_publisher_on_either_service_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("rogue");
    let opts = ["--scenario", "45:22", "--peer-timeout", "30"];
    let mut plant = start("kmpc-plant", "plant", &id, dir.path(), &opts);
    let mut controller = start("kmpc-controller", "controller", &id, dir.path(), &opts);
    assert!(wait_for_lines(
        &dir.path().join("trajectory.csv"),
        500,
        Duration::from_secs(60)
    ));
    let timeout = Duration::from_secs(3);
    let rogue_plant = PlantEndpoint::connect(Side::Plant, &id, Wake::Event, timeout);
    match rogue_plant {
        Err(e @ IpcError::Occupied { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains(&format!("kmpc/{id}/state already has its publisher"))
                    && text.contains("refused"),
                "{text}"
            );
            println!("second plant: {text}");
        }
        Err(e) => panic!("a second plant failed otherwise: {e}"),
        Ok(_) => panic!("a second plant was accepted"),
    }
    let rogue_controller = ControllerEndpoint::connect(Side::Controller, &id, Wake::Event, timeout);
    match rogue_controller {
        Err(e @ IpcError::Occupied { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains(&format!("kmpc/{id}/plan already has its publisher")),
                "{text}"
            );
            println!("second controller: {text}");
        }
        Err(e) => panic!("a second controller failed otherwise: {e}"),
        Ok(_) => panic!("a second controller was accepted"),
    }
    // Nor does the chaos soak's injector get in: a product run's services admit one publisher.
    match Injector::connect(&id, InjectInto::Plans) {
        Err(e @ IpcError::NoInjectorSlot { .. }) => {
            let text = e.to_string();
            assert!(text.contains("admits no second publisher"), "{text}");
        }
        Err(e) => panic!("an injector failed otherwise: {e}"),
        Ok(_) => panic!("an injector was accepted by a run that does not admit one"),
    }
    // The pair went on undisturbed.
    plant.expect_success(Duration::from_secs(60));
    controller.expect_success(Duration::from_secs(30));
    let report = read_report::<PlantReport>(&dir.path().join("plant.json"));
    assert_eq!(report.plan_validation.rejected, 0);
    assert_eq!(report.watchdog.trips, 0);
    assert!(report.passed, "{}", report.verdict);
}

#[test]
fn a_controller_of_another_run_id_does_not_connect() {
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("ours");
    let other = run_id("theirs");
    let mut plant = start(
        "kmpc-plant",
        "plant",
        &id,
        dir.path(),
        &[
            "--scenario",
            "30:22",
            "--clock",
            "lockstep",
            "--peer-timeout",
            "60",
        ],
    );
    let stranger_dir = dir.path().join("stranger");
    let mut stranger = start(
        "kmpc-controller",
        "controller",
        &other,
        &stranger_dir,
        &["--scenario", "30:22", "--peer-timeout", "2"],
    );
    let status = stranger
        .wait_for(Duration::from_secs(30))
        .expect("the stranger gives up");
    assert!(!status.success());
    let err = stranger.stderr_text();
    assert!(
        err.contains("the plant did not connect within 2s") && err.contains(&format!("`{other}`")),
        "{err}"
    );
    // Our plant is still waiting for its own controller, and runs with it.
    assert!(
        plant.child.try_wait().unwrap().is_none(),
        "the plant gave up"
    );
    let mut controller = start(
        "kmpc-controller",
        "controller",
        &id,
        dir.path(),
        &["--scenario", "30:22", "--peer-timeout", "30"],
    );
    plant.expect_success(Duration::from_secs(60));
    controller.expect_success(Duration::from_secs(30));
    assert!(read_report::<PlantReport>(&dir.path().join("plant.json")).passed);
    println!("stranger: {}", err.trim());
}
