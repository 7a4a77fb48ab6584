//! Round trips over the hardware-in-the-loop transport alone: the simulator
//! sends each vehicle a frame of a typical input's size and waits for it to
//! come back, vehicle after vehicle (lockstep), with 1, 2 and 4 vehicle
//! processes that echo what they get, waiting on wake-up events or busy
//! polling. Prints the median and p99 round trip and the lockstep steps/s.
//!
//! `cargo bench -p sim-host --bench hil`

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sim_host::hil::transport::{self, Link, PACKET_BYTES};

const ROLE: &str = "EDEI_HIL_BENCH_ECHO";
const STEPS: usize = 5_000;
const WARM_UP: usize = 200;
const FRAME: usize = 240;
const DEADLINE: Duration = Duration::from_secs(1);

/// How a side waits for the other.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    Events,
    Polling,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Events => "events",
            Mode::Polling => "polling",
        }
    }
}

/// Waits for the next frame on `link` until `deadline`; its length.
fn receive(link: &Link, buffer: &mut [u8], mode: Mode, deadline: Instant) -> Option<usize> {
    loop {
        if let Ok(Some(n)) = link.receive(buffer) {
            return Some(n);
        }
        let now = Instant::now();
        if now >= deadline {
            return None;
        }
        match mode {
            Mode::Events => {
                let _ = link.wait(deadline - now);
            }
            Mode::Polling => std::thread::yield_now(),
        }
    }
}

/// A vehicle process that sends back every frame it gets.
fn echo(run: &str, id: usize, mode: Mode) {
    let node = transport::node(&format!("edei-bench-echo-{id}")).unwrap();
    let link = Link::vehicle(&node, run, id).unwrap();
    let mut buffer = vec![0u8; PACKET_BYTES];
    loop {
        match receive(
            &link,
            &mut buffer,
            mode,
            Instant::now() + Duration::from_secs(5),
        ) {
            Some(n) => link.send(&buffer[..n]).unwrap(),
            None => return, // the simulator is gone
        }
    }
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn measure(n: usize, mode: Mode) {
    let run = format!("bench-{}-{n}-{}", std::process::id(), mode.name());
    let node = transport::node("edei-bench-simulator").unwrap();
    let links: Vec<Link> = (0..n)
        .map(|v| Link::simulator(&node, &run, v).unwrap())
        .collect();
    let mut children: Vec<Child> = (0..n)
        .map(|v| {
            Command::new(std::env::current_exe().unwrap())
                .env(ROLE, format!("{run}:{v}:{}", mode.name()))
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let started = Instant::now();
    while !links.iter().all(Link::connected) {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "echo processes did not connect"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let frame: Vec<u8> = (0..FRAME).map(|i| (i % 251) as u8 + 1).collect();
    let mut buffer = vec![0u8; PACKET_BYTES];
    let mut trips = Vec::with_capacity(STEPS * n);
    let mut missed = 0;
    let mut timed = Duration::ZERO;
    for step in 0..WARM_UP + STEPS {
        let step_started = Instant::now();
        for link in &links {
            let sent = Instant::now();
            link.send(&frame).unwrap();
            match receive(link, &mut buffer, mode, sent + DEADLINE) {
                Some(_) if step >= WARM_UP => trips.push(sent.elapsed().as_secs_f64() * 1e6),
                Some(_) => {}
                None => missed += 1,
            }
        }
        if step >= WARM_UP {
            timed += step_started.elapsed();
        }
    }
    drop(links);
    for child in &mut children {
        let _ = child.kill();
        let _ = child.wait();
    }
    trips.sort_by(f64::total_cmp);
    println!(
        "{:<8} {n} vehicles: round trip median {:6.1} us, p99 {:6.1} us; {:6.0} lockstep steps/s; {missed} missed",
        mode.name(),
        quantile(&trips, 0.5),
        quantile(&trips, 0.99),
        STEPS as f64 / timed.as_secs_f64()
    );
}

fn main() {
    if let Ok(role) = std::env::var(ROLE) {
        let parts: Vec<&str> = role.split(':').collect();
        let mode = if parts[2] == "polling" {
            Mode::Polling
        } else {
            Mode::Events
        };
        echo(parts[0], parts[1].parse().unwrap(), mode);
        return;
    }
    transport::clean_dead_nodes();
    for mode in [Mode::Events, Mode::Polling] {
        for n in [1, 2, 4] {
            measure(n, mode);
        }
    }
}
