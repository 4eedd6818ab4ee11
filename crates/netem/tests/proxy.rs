//! The proxy through real loopback sockets: what it does to traffic, that it does it the same
//! way for the same seed, and that it stays inside its bounds.

use netem::{Config, ConfigError, Decider, Direction, Impairment, Proxy, StartError};
use std::collections::{BTreeSet, HashMap};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

/// A target that records the sequence numbers it gets and echoes each datagram back.
struct Echo {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Vec<u32>>>,
}

impl Echo {
    fn start() -> Self {
        let s = UdpSocket::bind(loopback()).unwrap();
        s.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
        let addr = s.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut seen = Vec::new();
            let mut buf = [0u8; 2048];
            while !st.load(Ordering::Relaxed) {
                if let Ok((n, from)) = s.recv_from(&mut buf) {
                    if n >= 4 {
                        seen.push(u32::from_le_bytes(buf[..4].try_into().unwrap()));
                    }
                    let _ = s.send_to(&buf[..n], from);
                }
            }
            seen
        });
        Self {
            addr,
            stop,
            thread: Some(thread),
        }
    }

    fn finish(mut self) -> Vec<u32> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap()
    }
}

fn config(target: SocketAddr, up: Impairment, down: Impairment, seed: u64) -> Config {
    Config {
        up,
        down,
        seed,
        max_datagrams: Some(1_000_000),
        max_duration: Some(Duration::from_secs(60)),
        ..Config::transparent(loopback(), target)
    }
}

/// Sends `n` numbered datagrams through `proxy`, one every `gap`, and collects the echoes
/// until `settle` after the last one: (sequence, round-trip time).
fn exchange(proxy: SocketAddr, n: u32, gap: Duration, settle: Duration) -> Vec<(u32, Duration)> {
    let c = UdpSocket::bind(loopback()).unwrap();
    c.set_read_timeout(Some(Duration::from_micros(200)))
        .unwrap();
    let mut sent_at = HashMap::new();
    let mut got = Vec::new();
    let mut buf = [0u8; 2048];
    let mut drain = |got: &mut Vec<(u32, Duration)>, sent_at: &HashMap<u32, Instant>| {
        while let Ok(k) = c.recv(&mut buf) {
            if k >= 4 {
                let seq = u32::from_le_bytes(buf[..4].try_into().unwrap());
                got.push((seq, sent_at[&seq].elapsed()));
            }
        }
    };
    let t0 = Instant::now();
    for i in 0..n {
        let due = t0 + gap * i;
        while Instant::now() < due {
            drain(&mut got, &sent_at);
        }
        let mut payload = [0u8; 32];
        payload[..4].copy_from_slice(&i.to_le_bytes());
        sent_at.insert(i, Instant::now());
        c.send_to(&payload, proxy).unwrap();
    }
    // Wait for the stragglers up to `settle`, and no longer once everything sent is back (a
    // loaded machine can hold the proxy thread off the CPU for tens of milliseconds).
    let end = Instant::now() + settle;
    let all_back = |got: &Vec<(u32, Duration)>| {
        got.iter()
            .map(|g| g.0)
            .collect::<std::collections::HashSet<_>>()
            .len()
            == n as usize
    };
    while Instant::now() < end && !all_back(&got) {
        drain(&mut got, &sent_at);
    }
    drain(&mut got, &sent_at); // duplicates that arrive with the last ones
    got
}

#[test]
fn decisions_are_a_function_of_seed_direction_and_index_at_the_configured_rates() {
    let imp = Impairment {
        drop: 0.1,
        duplicate: 0.01,
        reorder: 0.02,
        delay: Duration::from_millis(2),
        jitter: Duration::from_millis(5),
        ..Impairment::NONE
    };
    let seq = |seed, dir| {
        let mut d = Decider::new(seed, dir, imp);
        (0..100_000).map(|_| d.decide()).collect::<Vec<_>>()
    };
    let a = seq(7, Direction::Up);
    assert_eq!(
        a,
        seq(7, Direction::Up),
        "same seed, same direction: same fates"
    );
    assert_ne!(
        a,
        seq(7, Direction::Down),
        "the directions draw independent streams"
    );
    assert_ne!(a, seq(8, Direction::Up), "another seed, other fates");
    let n = a.len() as f64;
    let frac = |f: &dyn Fn(&netem::Decision) -> bool| a.iter().filter(|d| f(d)).count() as f64 / n;
    // Binomial: 4 standard deviations of p(1-p)/n at n = 1e5 are under 0.004 for p = 0.1.
    assert!(
        (frac(&|d| d.drop) - 0.1).abs() < 0.004,
        "drop {}",
        frac(&|d| d.drop)
    );
    assert!(
        (frac(&|d| d.duplicate) - 0.009).abs() < 0.0015,
        "dup {}",
        frac(&|d| d.duplicate)
    );
    assert!(
        (frac(&|d| d.reorder) - 0.018).abs() < 0.002,
        "reorder {}",
        frac(&|d| d.reorder)
    );
    for d in a.iter().filter(|d| !d.drop) {
        assert!(
            d.delay >= imp.delay && d.delay <= imp.delay + imp.jitter,
            "{:?}",
            d.delay
        );
    }
    let mean_ms = a
        .iter()
        .filter(|d| !d.drop)
        .map(|d| d.delay.as_secs_f64() * 1e3)
        .sum::<f64>()
        / a.iter().filter(|d| !d.drop).count() as f64;
    assert!(
        (mean_ms - 4.5).abs() < 0.05,
        "mean delay {mean_ms} ms (2 + 5/2 expected)"
    );
}

#[test]
fn a_transparent_proxy_forwards_everything_both_ways_in_order_and_learns_the_client() {
    let echo = Echo::start();
    let proxy = Proxy::start(config(echo.addr, Impairment::NONE, Impairment::NONE, 1)).unwrap();
    // Settle up to 2 s: without impairments everything comes back, so the wait ends as soon as
    // it has (a 100 ms settle once lost the tail to a CI machine busy with other tests).
    let got = exchange(
        proxy.local_addr(),
        2000,
        Duration::from_micros(100),
        Duration::from_secs(2),
    );
    let seqs: Vec<u32> = got.iter().map(|g| g.0).collect();
    assert_eq!(seqs, (0..2000).collect::<Vec<_>>());
    let mut rtt: Vec<f64> = got.iter().map(|g| g.1.as_secs_f64() * 1e6).collect();
    rtt.sort_by(f64::total_cmp);
    // Measured on the 2-core VM with other tests running: p50 about 0.3-0.8 ms round trip through
    // the proxy (two extra hops each way), and 7.9 ms while two builds ran beside it: latency is
    // the machine's, so it is printed (docs/performance.md), not asserted.
    eprintln!(
        "transparent round trip through netem: p50 {:.0} µs, p99 {:.0} µs",
        rtt[1000], rtt[1980]
    );
    assert!(proxy.client().is_some());
    let stats = proxy.stop();
    assert_eq!(
        (stats.up.received, stats.up.forwarded, stats.up.dropped),
        (2000, 2000, 0)
    );
    assert_eq!((stats.down.received, stats.down.forwarded), (2000, 2000));
    assert_eq!(echo.finish().len(), 2000);
}

#[test]
fn loss_duplication_reordering_and_delay_show_in_the_traffic_and_the_counters() {
    let echo = Echo::start();
    let up = Impairment {
        drop: 0.1,
        duplicate: 0.05,
        reorder: 0.05,
        delay: Duration::from_millis(2),
        jitter: Duration::from_millis(5),
        ..Impairment::NONE
    };
    let proxy = Proxy::start(config(echo.addr, up, Impairment::NONE, 42)).unwrap();
    let n = 3000;
    let got = exchange(
        proxy.local_addr(),
        n,
        Duration::from_micros(300),
        Duration::from_millis(300),
    );
    let stats = proxy.stop();
    let target_saw = echo.finish();
    eprintln!("{stats}");
    let s = stats.up;
    assert_eq!(s.received, u64::from(n));
    // Everything is accounted for: each datagram is dropped, or forwarded once or twice.
    assert_eq!(s.forwarded, s.received - s.dropped + s.duplicated);
    assert_eq!(target_saw.len() as u64, s.forwarded);
    // 3000 draws at p = 0.1: 4 standard deviations is ±66.
    assert!((s.dropped as i64 - 300).abs() < 66, "dropped {}", s.dropped);
    let unique: BTreeSet<u32> = target_saw.iter().copied().collect();
    assert_eq!(unique.len() as u64, s.received - s.dropped);
    assert!(target_saw.len() > unique.len(), "duplicates arrived");
    let inversions = target_saw.windows(2).filter(|w| w[1] < w[0]).count();
    assert!(
        inversions > 50,
        "jitter and holds reorder: {inversions} inversions"
    );
    assert!(s.reordered > 100, "{s:?}");
    // Delay: every round trip is at least the 2 ms fixed delay; the median is near 2 + 5/2.
    let mut rtt: Vec<f64> = got.iter().map(|g| g.1.as_secs_f64() * 1e3).collect();
    rtt.sort_by(f64::total_cmp);
    assert!(rtt[0] >= 2.0, "min {} ms", rtt[0]);
    let p50 = rtt[rtt.len() / 2];
    eprintln!(
        "round trip with 2 ms delay + 5 ms jitter one way: min {:.2} ms, p50 {:.2} ms",
        rtt[0], p50
    );
    // The jitter is applied: uniform 0–5 ms on top of 2 ms puts the median near 4.5 ms; load
    // only adds to it (measured 6.85 ms while two builds ran beside it), so only the lower end
    // is a property of netem.
    assert!(p50 >= 3.5, "p50 {p50} ms");
}

#[test]
fn the_same_seed_drops_the_same_datagrams_and_another_seed_others() {
    let run = |seed| {
        let echo = Echo::start();
        let up = Impairment {
            drop: 0.2,
            ..Impairment::NONE
        };
        let proxy = Proxy::start(config(echo.addr, up, Impairment::NONE, seed)).unwrap();
        exchange(
            proxy.local_addr(),
            1000,
            Duration::from_micros(100),
            Duration::from_millis(50),
        );
        drop(proxy);
        echo.finish().into_iter().collect::<BTreeSet<u32>>()
    };
    let a = run(5);
    assert_eq!(a, run(5));
    assert_ne!(a, run(6));
    assert!((700..900).contains(&a.len()), "{}", a.len());
}

#[test]
fn it_stops_itself_at_its_datagram_bound_and_refuses_what_is_not_a_bounded_loopback_test() {
    let echo = Echo::start();
    let mut c = config(echo.addr, Impairment::NONE, Impairment::NONE, 0);
    c.max_datagrams = Some(100);
    let proxy = Proxy::start(c.clone()).unwrap();
    exchange(
        proxy.local_addr(),
        300,
        Duration::from_micros(200),
        Duration::from_millis(50),
    );
    let deadline = Instant::now() + Duration::from_secs(2);
    while !proxy.is_finished() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(proxy.is_finished());
    let s = proxy.stop();
    assert!(s.up.received + s.down.received <= 102, "{s:?}");
    drop(echo.finish());

    let far: SocketAddr = "192.0.2.1:9".parse().unwrap();
    let mut bad = c.clone();
    bad.target = far;
    assert!(matches!(
        Proxy::start(bad),
        Err(StartError::Config(ConfigError::NotLoopback {
            which: "target",
            ..
        }))
    ));
    let mut bad = c.clone();
    bad.max_datagrams = None;
    bad.max_duration = None;
    assert!(matches!(
        Proxy::start(bad),
        Err(StartError::Config(ConfigError::Unbounded))
    ));
    let mut bad = c;
    bad.down.drop = 1.5;
    let e = Proxy::start(bad).unwrap_err();
    assert_eq!(e.to_string(), "netem: down: drop = 1.5 must be in [0, 1]");
}

/// `late` delays the datagrams it picks by `late_by` on top of the rest, at the asked rate,
/// and with `late` = 0 there is no fifth draw: `late_by` alone changes no decision.
#[test]
fn late_datagrams_come_late_at_their_rate_and_leave_other_streams_alone() {
    let base = Impairment {
        drop: 0.1,
        delay: Duration::from_millis(2),
        ..Impairment::NONE
    };
    let late = Impairment {
        late: 0.25,
        late_by: Duration::from_millis(30),
        ..base
    };
    let mut plain = Decider::new(7, Direction::Up, base);
    let mut with_late = Decider::new(7, Direction::Up, late);
    let n = 20_000;
    let mut late_count = 0;
    for _ in 0..n {
        let (d, p) = (with_late.decide(), plain.decide());
        if !p.drop {
            assert_eq!(p.delay, Duration::from_millis(2), "{p:?}");
        }
        if d.drop {
            continue;
        }
        assert!(
            d.delay == Duration::from_millis(2) || d.delay == Duration::from_millis(32),
            "{d:?}"
        );
        late_count += usize::from(d.delay == Duration::from_millis(32));
    }
    // 0.25 of the ~18 000 delivered: 4 500, binomial σ ≈ 58; 5σ either side.
    let delivered = n as f64 * 0.9;
    assert!(
        (late_count as f64 - 0.25 * delivered).abs() < 300.0,
        "{late_count} late of about {delivered}"
    );
    // With `late` = 0 the stream stays the four-draw stream whatever `late_by` says.
    let mut a = Decider::new(9, Direction::Down, base);
    let mut b = Decider::new(
        9,
        Direction::Down,
        Impairment {
            late_by: Duration::from_secs(1),
            ..base
        },
    );
    for _ in 0..1000 {
        assert_eq!(a.decide(), b.decide());
    }
}
