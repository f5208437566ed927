//! Control files of `kmpc simulate`: any bytes either parse into rows that the schedule then
//! accepts or refuses with a reason, or are refused with the file (and line) named; never a panic.
#![no_main]

use kmpc_plant::control_csv::read_control_rows;
use kmpc_plant::replay::ControlSchedule;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match read_control_rows(data, "fuzz.csv") {
        Ok(parsed) => {
            assert_eq!(parsed.rows.len(), parsed.lines.len());
            assert!(!parsed.rows.is_empty());
            if let Ok(schedule) = ControlSchedule::new(&parsed.rows) {
                assert_eq!(schedule.len(), parsed.rows.len());
            }
        }
        Err(err) => assert!(err.place.starts_with("fuzz.csv"), "{err}"),
    }
});
