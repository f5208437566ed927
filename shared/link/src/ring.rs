//! A preallocated single-producer single-consumer ring, and a writer thread that drains it: the
//! control loop pushes fixed-size records (trajectory rows, log events) without allocating,
//! locking or doing I/O; the writer, outside the loop, formats and writes them.
//!
//! A full ring never blocks the producer: the record is dropped and counted.

use std::cell::UnsafeCell;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

struct Ring<T> {
    slots: Box<[UnsafeCell<MaybeUninit<T>>]>,
    /// Records pushed so far (the producer's index).
    head: AtomicUsize,
    /// Records popped so far (the consumer's index).
    tail: AtomicUsize,
    dropped: AtomicU64,
}

// SAFETY: a slot is written only by the one producer before `head` is published (Release) and
// read only by the one consumer after it observed `head` (Acquire); `T: Copy` has no drop.
unsafe impl<T: Copy + Send> Sync for Ring<T> {}

/// The pushing end (owned by the control loop).
pub struct Producer<T> {
    ring: Arc<Ring<T>>,
}

/// The draining end (owned by the writer).
pub struct Consumer<T> {
    ring: Arc<Ring<T>>,
}

/// A ring holding up to `capacity` records (at least 1), allocated here once and prefaulted:
/// every slot is written, so all its pages are resident from the start. Without that, a large
/// ring filled slowly (the soak's trajectory ring: 8192 rows at 10 rows/s) touches new pages for
/// its first 13 minutes and the process's resident memory grows by about 47 KiB a minute.
pub fn ring<T: Copy + Send>(capacity: usize) -> (Producer<T>, Consumer<T>) {
    let slots: Box<[UnsafeCell<MaybeUninit<T>>]> = (0..capacity.max(1))
        .map(|_| UnsafeCell::new(MaybeUninit::uninit()))
        .collect();
    for slot in slots.iter() {
        // SAFETY: the slot is ours alone here; a zeroed MaybeUninit is a valid value of it.
        // Volatile, so the write that faults the page in is not optimised away.
        unsafe { std::ptr::write_volatile(slot.get(), MaybeUninit::zeroed()) };
    }
    let ring = Arc::new(Ring {
        slots,
        head: AtomicUsize::new(0),
        tail: AtomicUsize::new(0),
        dropped: AtomicU64::new(0),
    });
    (
        Producer {
            ring: Arc::clone(&ring),
        },
        Consumer { ring },
    )
}

impl<T: Copy + Send> Producer<T> {
    /// Appends `record`; when the ring is full the record is dropped (counted) and `false`
    /// returned. Wait-free, allocation-free.
    pub fn push(&mut self, record: T) -> bool {
        let r = &*self.ring;
        let head = r.head.load(Ordering::Relaxed);
        let tail = r.tail.load(Ordering::Acquire);
        if head.wrapping_sub(tail) >= r.slots.len() {
            r.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        // SAFETY: the slot is free (the consumer is past it) and only this producer writes.
        unsafe { (*r.slots[head % r.slots.len()].get()).write(record) };
        r.head.store(head.wrapping_add(1), Ordering::Release);
        true
    }

    /// Records dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.ring.dropped.load(Ordering::Relaxed)
    }
}

impl<T: Copy + Send> Consumer<T> {
    /// Takes the oldest record, if any.
    pub fn pop(&mut self) -> Option<T> {
        let r = &*self.ring;
        let tail = r.tail.load(Ordering::Relaxed);
        let head = r.head.load(Ordering::Acquire);
        if tail == head {
            return None;
        }
        // SAFETY: the producer published this slot (Acquire above) and will not reuse it until
        // `tail` moves past it.
        let record = unsafe { (*r.slots[tail % r.slots.len()].get()).assume_init() };
        r.tail.store(tail.wrapping_add(1), Ordering::Release);
        Some(record)
    }

    /// Records dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.ring.dropped.load(Ordering::Relaxed)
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
        let (mut tx, mut rx) = ring::<u32>(4);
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
        let (mut tx, rx) = ring::<u64>(64);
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
