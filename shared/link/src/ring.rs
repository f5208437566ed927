//! A preallocated single-producer single-consumer ring ([`heapless::spsc::Queue`]), and a
//! writer thread that drains it: the control loop pushes fixed-size records (trajectory rows,
//! log events) without allocating, locking or doing I/O; the writer, outside the loop, formats
//! and writes them.
//!
//! A full ring never blocks the producer: the record is dropped and counted.

use heapless::spsc::{self, Queue};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// The storage length `N` of a ring holding `capacity` records: a [`heapless::spsc::Queue`]
/// of length `N` holds `N - 1`. For the const argument of [`ring`]:
/// `ring::<Row, { ring_slots(8192) }>()` holds 8192 rows.
pub const fn ring_slots(capacity: usize) -> usize {
    capacity + 1
}

/// The pushing end (owned by the control loop).
pub struct Producer<T: 'static> {
    queue: spsc::Producer<'static, T>,
    dropped: Arc<AtomicU64>,
}

/// The draining end (owned by the writer).
pub struct Consumer<T: 'static> {
    queue: spsc::Consumer<'static, T>,
    dropped: Arc<AtomicU64>,
}

/// A ring of storage length `N`, holding up to `N - 1` records (see [`ring_slots`]), allocated
/// here once and prefaulted: every slot is written (with `T::default()`) and taken back, so all
/// its pages are resident from the start. Without that, a large ring filled slowly (the soak's
/// trajectory ring: 8192 rows at 10 rows/s) touches new pages for its first 13 minutes and the
/// process's resident memory grows by about 47 KiB a minute.
///
/// The storage lives for the rest of the process (it is leaked, so that both ends can move to
/// other threads): make rings at start-up, not per maneuver.
pub fn ring<T: Copy + Default + Send, const N: usize>() -> (Producer<T>, Consumer<T>) {
    let queue: &'static mut Queue<T, N> = Box::leak(Box::new(Queue::new()));
    let (mut tx, mut rx) = queue.split();
    for _ in 0..N {
        // One record in and out per slot: the queue's window moves over all N slots.
        let _ = tx.enqueue(T::default());
        rx.dequeue();
    }
    let dropped = Arc::new(AtomicU64::new(0));
    (
        Producer {
            queue: tx,
            dropped: Arc::clone(&dropped),
        },
        Consumer { queue: rx, dropped },
    )
}

impl<T: Copy + Send> Producer<T> {
    /// Appends `record`; when the ring is full the record is dropped (counted) and `false`
    /// returned. Wait-free, allocation-free.
    pub fn push(&mut self, record: T) -> bool {
        let pushed = self.queue.enqueue(record).is_ok();
        if !pushed {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        pushed
    }

    /// Records dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Records the ring holds at most.
    pub fn capacity(&self) -> usize {
        self.queue.capacity()
    }
}

impl<T: Copy + Send> Consumer<T> {
    /// Takes the oldest record, if any.
    pub fn pop(&mut self) -> Option<T> {
        self.queue.dequeue()
    }

    /// Records dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A thread that drains a ring into a sink every `period` until finished.
pub struct Writer<S> {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<(S, std::io::Result<u64>, u64)>,
}

/// Starts a writer thread: every `period` it pops all records and hands each to `write(&mut
/// sink, record)`; after [`Writer::finish`] it drains what is left and returns the sink. The
/// thread inherits the caller's scheduling: start it before switching the loop to SCHED_FIFO.
pub fn spawn_writer<T, S, W>(
    mut consumer: Consumer<T>,
    mut sink: S,
    period: Duration,
    mut write: W,
) -> Writer<S>
where
    T: Copy + Send + 'static,
    S: Send + 'static,
    W: FnMut(&mut S, &T) -> std::io::Result<()> + Send + 'static,
{
    let stop = Arc::new(AtomicBool::new(false));
    let stop_seen = Arc::clone(&stop);
    let thread = std::thread::spawn(move || {
        let mut written = 0u64;
        let mut result = Ok(());
        loop {
            let last_round = stop_seen.load(Ordering::Acquire);
            while let Some(record) = consumer.pop() {
                if result.is_ok() {
                    result = write(&mut sink, &record);
                    written += 1;
                }
            }
            if last_round {
                break;
            }
            std::thread::sleep(period);
        }
        let dropped = consumer.dropped();
        (sink, result.map(|()| written), dropped)
    });
    Writer { stop, thread }
}

impl<S> Writer<S> {
    /// Stops the writer after it drained the ring; returns the sink, the records written (or the
    /// first write error) and the records the producer dropped.
    pub fn finish(self) -> (S, std::io::Result<u64>, u64) {
        self.stop.store(true, Ordering::Release);
        self.thread.join().expect("the ring writer thread panicked")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_arrive_in_order_and_overflow_is_counted() {
        let (mut tx, mut rx) = ring::<u32, { ring_slots(4) }>();
        assert_eq!(tx.capacity(), 4);
        for i in 0..4 {
            assert!(tx.push(i));
        }
        assert!(!tx.push(99), "a full ring refuses");
        assert_eq!(tx.dropped(), 1);
        assert_eq!(rx.pop(), Some(0));
        assert!(tx.push(4));
        let rest: Vec<u32> = std::iter::from_fn(|| rx.pop()).collect();
        assert_eq!(rest, vec![1, 2, 3, 4]);
        assert_eq!(rx.pop(), None);
    }

    #[test]
    fn a_writer_thread_receives_everything_pushed_across_threads() {
        let (mut tx, rx) = ring::<u64, { ring_slots(64) }>();
        let writer = spawn_writer(rx, Vec::new(), Duration::from_millis(1), |v, r| {
            v.push(*r);
            Ok(())
        });
        let mut pushed = Vec::new();
        for i in 0..10_000u64 {
            while !tx.push(i) {
                std::thread::yield_now();
            }
            pushed.push(i);
        }
        let (got, written, dropped) = writer.finish();
        assert_eq!(got, pushed);
        assert_eq!(written.unwrap(), 10_000);
        assert_eq!(dropped, tx.dropped());
    }
}
