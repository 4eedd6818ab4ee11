//! `netem`: a loopback UDP impairment proxy for link-fault tests (see the library docs).

use clap::Parser;
use netem::{Config, Impairment, Proxy};
use std::io::Write;
use std::net::SocketAddr;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Debug, Parser)]
#[command(
    name = "netem",
    version,
    about = "Loopback UDP impairment proxy: seeded drop, duplicate, reorder, delay, jitter and late delivery per direction",
    long_about = "Loopback UDP impairment proxy: seeded drop, duplicate, reorder, delay, jitter and late delivery per direction.\n\n\
        Listens on --listen, forwards every datagram to --target, and what the target sends back to the \
        latest client (as a MAVLink udpin end would). The --drop/--dup/--reorder/--delay-ms/--jitter-ms/--late/--late-by-ms \
        options set both directions; --up-* (client to target) and --down-* (target to client) override \
        one direction. Decisions are a pure function of --seed and the datagram's index in its direction.\n\n\
        Prints `netem: listening on ADDR` on stdout once bound, and the counters of both directions on \
        stderr at exit (SIGINT/SIGTERM, or a bound reached). Loopback addresses only."
)]
struct Args {
    /// Listening address (clients send here); port 0 picks a free port.
    #[arg(long, default_value = "127.0.0.1:0", value_name = "ADDR")]
    listen: SocketAddr,
    /// Where datagrams go.
    #[arg(long, value_name = "ADDR")]
    target: SocketAddr,
    /// Drop probability, both directions.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    drop: f64,
    /// Duplicate probability, both directions.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    dup: f64,
    /// Reorder probability (held behind the next datagram), both directions.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    reorder: f64,
    /// Fixed delay, both directions [ms].
    #[arg(long, default_value_t = 0.0, value_name = "MS")]
    delay_ms: f64,
    /// Extra delay uniform in [0, J], both directions [ms].
    #[arg(long, default_value_t = 0.0, value_name = "J")]
    jitter_ms: f64,
    /// Probability of a late datagram (delivered --late-by-ms after its delay, so later
    /// traffic overtakes it), both directions.
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    late: f64,
    /// How late a late datagram is, both directions [ms].
    #[arg(long, default_value_t = 0.0, value_name = "MS")]
    late_by_ms: f64,
    /// Client → target drop probability.
    #[arg(long, value_name = "P")]
    up_drop: Option<f64>,
    /// Client → target duplicate probability.
    #[arg(long, value_name = "P")]
    up_dup: Option<f64>,
    /// Client → target reorder probability.
    #[arg(long, value_name = "P")]
    up_reorder: Option<f64>,
    /// Client → target delay [ms].
    #[arg(long, value_name = "MS")]
    up_delay_ms: Option<f64>,
    /// Client → target jitter [ms].
    #[arg(long, value_name = "J")]
    up_jitter_ms: Option<f64>,
    /// Client → target late probability.
    #[arg(long, value_name = "P")]
    up_late: Option<f64>,
    /// Client → target lateness [ms].
    #[arg(long, value_name = "MS")]
    up_late_by_ms: Option<f64>,
    /// Target → client drop probability.
    #[arg(long, value_name = "P")]
    down_drop: Option<f64>,
    /// Target → client duplicate probability.
    #[arg(long, value_name = "P")]
    down_dup: Option<f64>,
    /// Target → client reorder probability.
    #[arg(long, value_name = "P")]
    down_reorder: Option<f64>,
    /// Target → client delay [ms].
    #[arg(long, value_name = "MS")]
    down_delay_ms: Option<f64>,
    /// Target → client jitter [ms].
    #[arg(long, value_name = "J")]
    down_jitter_ms: Option<f64>,
    /// Target → client late probability.
    #[arg(long, value_name = "P")]
    down_late: Option<f64>,
    /// Target → client lateness [ms].
    #[arg(long, value_name = "MS")]
    down_late_by_ms: Option<f64>,
    /// Seed of the decision streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Stop after this many datagrams received (both directions).
    #[arg(long, default_value_t = 10_000_000, value_name = "N")]
    max_datagrams: u64,
    /// Stop after this long [s].
    #[arg(long, default_value_t = 600.0, value_name = "S")]
    max_seconds: f64,
}

fn ms(name: &str, v: f64) -> anyhow::Result<Duration> {
    anyhow::ensure!(
        v.is_finite() && (0.0..=60_000.0).contains(&v),
        "--{name} must be in [0, 60000] ms, got {v}"
    );
    Ok(Duration::from_secs_f64(v / 1000.0))
}

fn impairment(base: &Args, prefix: &str, o: [Option<f64>; 7]) -> anyhow::Result<Impairment> {
    // A delay names the option it came from: the direction's own, or the one for both.
    let delay = |k: usize, name: &str, both: f64| match o[k] {
        Some(v) => ms(&format!("{prefix}{name}"), v),
        None => ms(name, both),
    };
    Ok(Impairment {
        drop: o[0].unwrap_or(base.drop),
        duplicate: o[1].unwrap_or(base.dup),
        reorder: o[2].unwrap_or(base.reorder),
        delay: delay(3, "delay-ms", base.delay_ms)?,
        jitter: delay(4, "jitter-ms", base.jitter_ms)?,
        late: o[5].unwrap_or(base.late),
        late_by: delay(6, "late-by-ms", base.late_by_ms)?,
    })
}

fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.max_seconds.is_finite() && args.max_seconds > 0.0,
        "--max-seconds must be > 0, got {}",
        args.max_seconds
    );
    let up = impairment(
        &args,
        "up-",
        [
            args.up_drop,
            args.up_dup,
            args.up_reorder,
            args.up_delay_ms,
            args.up_jitter_ms,
            args.up_late,
            args.up_late_by_ms,
        ],
    )?;
    let down = impairment(
        &args,
        "down-",
        [
            args.down_drop,
            args.down_dup,
            args.down_reorder,
            args.down_delay_ms,
            args.down_jitter_ms,
            args.down_late,
            args.down_late_by_ms,
        ],
    )?;
    let config = Config {
        listen: args.listen,
        target: args.target,
        up,
        down,
        seed: args.seed,
        max_datagrams: Some(args.max_datagrams),
        max_duration: Some(Duration::from_secs_f64(args.max_seconds)),
    };
    let shutdown = rt::Shutdown::install()?;
    let proxy = Proxy::start(config)?;
    println!("netem: listening on {}", proxy.local_addr());
    std::io::stdout().flush().ok();
    eprintln!(
        "netem: {} -> {}, seed {}, up {up:?}, down {down:?}",
        proxy.local_addr(),
        args.target,
        args.seed
    );
    let start = Instant::now();
    while !shutdown.requested() && !proxy.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
    }
    let why = if proxy.is_finished() {
        "bound reached"
    } else {
        "signal"
    };
    let stats = proxy.stop();
    eprint!("{stats}");
    eprintln!(
        "netem: stopped ({why}) after {:.3} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("netem: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
