//! The one line under a measurement that ran without some of SCHED_FIFO, mlockall and
//! keep-awake: which were missing, and the options that give the real-time figures (the defaults
//! leave them off: SCHED_FIFO and mlockall need root, and keep-awake burns both cores).

use kmpc_link::rt::{RealTimeMeasure, RtStatus};

/// The note for a measurement whose processes reported `statuses`, or `None` when every measure
/// was in effect in every process. `offered` are the measures the command has an option for.
pub fn real_time_note<'a>(
    statuses: impl IntoIterator<Item = &'a RtStatus>,
    offered: &[RealTimeMeasure],
) -> Option<String> {
    let mut missing: Vec<RealTimeMeasure> = statuses
        .into_iter()
        .flat_map(RtStatus::not_in_effect)
        .filter(|m| offered.contains(m))
        .collect();
    missing.sort();
    missing.dedup();
    note_for(&missing)
}

/// The note for the `missing` measures (`None` when none is missing).
pub fn note_for(missing: &[RealTimeMeasure]) -> Option<String> {
    if missing.is_empty() {
        return None;
    }
    let names: Vec<&str> = missing.iter().map(|m| m.name()).collect();
    let options: Vec<&str> = missing.iter().map(|m| m.option()).collect();
    let as_root: Vec<&str> = missing
        .iter()
        .filter(|m| m.needs_root())
        .map(|m| m.option().split(' ').next().unwrap_or_default())
        .collect();
    let root = match as_root.as_slice() {
        [] => String::new(),
        [one] => format!("{one} needs root; "),
        many => format!("{} need root; ", many.join(" and ")),
    };
    Some(format!(
        "note: measured without {}; for the real-time figures add {} ({root}docs/process-pair.md)",
        names.join(", "),
        options.join(" ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(fifo: &str, mlock: &str, keep_awake: &str) -> RtStatus {
        RtStatus {
            pinned: "ok".into(),
            fifo: fifo.into(),
            mlock: mlock.into(),
            keep_awake: keep_awake.into(),
        }
    }

    #[test]
    fn names_what_is_missing_in_any_process_once() {
        let plant = status("ok", "not requested", "not requested");
        let controller = status("refused: EPERM", "not requested", "ok");
        let note = real_time_note([&plant, &controller], &RealTimeMeasure::ALL).unwrap();
        assert_eq!(
            note,
            "note: measured without SCHED_FIFO, mlockall, keep-awake; for the real-time figures \
             add --fifo 80 --mlock --keep-awake (--fifo and --mlock need root; \
             docs/process-pair.md)"
        );
    }

    #[test]
    fn silent_when_everything_offered_is_in_effect() {
        let granted = status("ok", "not requested", "ok");
        let offered = [RealTimeMeasure::Fifo, RealTimeMeasure::KeepAwake];
        assert_eq!(real_time_note([&granted], &offered), None);
        assert_eq!(
            real_time_note([&granted], &RealTimeMeasure::ALL).unwrap(),
            "note: measured without mlockall; for the real-time figures add --mlock (--mlock needs \
             root; docs/process-pair.md)"
        );
        let no_spinner = status("ok", "ok", "not requested");
        assert_eq!(
            real_time_note([&no_spinner], &RealTimeMeasure::ALL).unwrap(),
            "note: measured without keep-awake; for the real-time figures add --keep-awake \
             (docs/process-pair.md)"
        );
    }
}
