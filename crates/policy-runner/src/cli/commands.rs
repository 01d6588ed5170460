//! The three modes: log replay, closed-loop simulation, latency benchmark.

use super::args::KernelChoice;
use super::model::Model;
use super::output::{check_output, read_bounded, short, sig17, AtomicFile, JsonObject};
use super::{CliError, Report};
use crate::int_policy::IntPolicy;
use crate::log::{line_kind, LineKind, LogColumns, MAX_LINE_BYTES, OBSERVATION_COLUMNS};
use crate::simulate::{closed_loop_run, integrator_for_period, run_policy, PolicyRunError};
use crate::weights::MAX_FILE_BYTES;
use mrd_core::closed_loop::{periods_in, ClosedLoopError};
use mrd_core::damper::MrDamperParams;
use mrd_core::env::{ObservationKind, OBSERVATION_SCALE};
use mrd_core::metrics::{SAMPLES_NAME, SUMMARY_NAMES};
use mrd_core::road::RoadClass;
use std::borrow::ToOwned;
use std::hint::black_box;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::string::{String, ToString};
use std::time::Instant;
use std::vec::Vec;
use std::{format, vec};

/// The bytes of the weights file at `path` (exit 4 if unreadable, 3 if too long).
fn read_weights(path: &Path) -> Result<Vec<u8>, CliError> {
    read_bounded(path, MAX_FILE_BYTES, "weights file")
}

fn require_observation_inputs(policy: &Model<'_>, path: &Path, mode: &str) -> Result<(), CliError> {
    if ObservationKind::from_len(policy.n_inputs()).is_none() {
        let kinds: Vec<String> = ObservationKind::ALL.iter().map(|k| format!("{} ({})", k.name(), k.len())).collect();
        return Err(CliError::BadWeights(format!(
            "{}: the policy has {} inputs; {mode} provides the observation kinds {} (the leading columns of {})",
            path.display(),
            policy.n_inputs(),
            kinds.join(", "),
            OBSERVATION_COLUMNS.join(", ")
        )));
    }
    Ok(())
}

/// `--log`: one decision per data row.
pub fn replay(weights: &Path, log: &Path, out: Option<&Path>, json: bool, report: &mut Report) -> Result<(), CliError> {
    if let Some(p) = out {
        check_output("--out", p, &[("--weights", weights), ("--log", log)])?;
    }
    let bytes = read_weights(weights)?;
    let policy = Model::load(&bytes, weights)?;
    require_observation_inputs(&policy, weights, "log replay")?;
    // Streamed line by line in constant memory: no line may exceed MAX_LINE_BYTES.
    let file = std::fs::File::open(log).map_err(|e| CliError::Io(format!("{}: cannot read: {e}", log.display())))?;
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let mut file = match out {
        Some(p) => {
            let mut f = AtomicFile::create(p)?;
            f.write("row,time_s,action,current_a,fallback\n")?;
            Some(f)
        }
        None => None,
    };
    let mut controller = policy.controller();
    let mut columns: Option<LogColumns> = None;
    let (mut rows, mut compared, mut agreed) = (0u64, 0u64, 0u64);
    let mut first_disagreement: Option<u64> = None;
    let mut line_buf = String::new();
    let mut bytes: Vec<u8> = Vec::with_capacity(MAX_LINE_BYTES + 1);
    let mut line_no = 0u64;
    loop {
        bytes.clear();
        let n = (&mut reader)
            .take(MAX_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut bytes)
            .map_err(|e| CliError::Io(format!("{}: cannot read: {e}", log.display())))?;
        if n == 0 {
            break;
        }
        line_no += 1;
        if bytes.last() == Some(&b'\n') {
            bytes.pop();
        } else if bytes.len() > MAX_LINE_BYTES {
            return Err(CliError::BadInput(format!(
                "{}:{line_no}: line longer than {MAX_LINE_BYTES} bytes (not a closed-loop log?)",
                log.display()
            )));
        }
        let line = std::str::from_utf8(&bytes)
            .map_err(|_| CliError::BadInput(format!("{}:{line_no}: not UTF-8 text", log.display())))?;
        if line_kind(line) != LineKind::Content {
            continue;
        }
        let at = |e: crate::log::LogError| CliError::BadInput(format!("{}:{line_no}: {e}", log.display()));
        let Some(cols) = columns else {
            let cols = LogColumns::parse_header(line).map_err(at)?;
            if cols.observation_count() < policy.n_inputs() {
                return Err(CliError::BadInput(format!(
                    "{}:{line_no}: column {} missing from the header: the policy observes the first {} of {}",
                    log.display(),
                    cols.first_missing_observation().unwrap_or("?"),
                    policy.n_inputs(),
                    OBSERVATION_COLUMNS.join(", ")
                )));
            }
            columns = Some(cols);
            continue;
        };
        let row = cols.parse_row(line).map_err(at)?;
        let d = controller.decide(row.raw.get(..policy.n_inputs()).unwrap_or(&row.raw));
        if let Some(a) = row.action {
            compared += 1;
            if a as usize == d.level {
                agreed += 1;
            } else if first_disagreement.is_none() {
                first_disagreement = Some(rows);
            }
        }
        if let Some(f) = file.as_mut() {
            line_buf.clear();
            let time = row.time_s.map(short).unwrap_or_default();
            line_buf.push_str(&format!(
                "{rows},{time},{},{},{}\n",
                d.level,
                short(d.current_a),
                u8::from(d.is_fallback())
            ));
            f.write(&line_buf)?;
        }
        rows += 1;
    }
    if columns.is_none() {
        return Err(CliError::BadInput(format!(
            "{}: no header line (need the columns {})",
            log.display(),
            OBSERVATION_COLUMNS[..policy.n_inputs().min(OBSERVATION_COLUMNS.len())].join(", ")
        )));
    }
    if let Some(f) = file {
        f.commit()?;
    }
    let fraction = (compared > 0).then(|| agreed as f64 / compared as f64);
    if json {
        let mut o = JsonObject::new();
        o.str("weights", &weights.display().to_string()).str("log", &log.display().to_string());
        match out {
            Some(p) => o.str("out", &p.display().to_string()),
            None => o.raw("out", "null".to_owned()),
        };
        o.int("rows", rows).int("fallbacks", controller.fallbacks());
        if compared > 0 {
            o.int("compared", compared).int("agreements", agreed).num("agreement_fraction", fraction.unwrap_or(0.0));
            match first_disagreement {
                Some(r) => o.int("first_disagreement_row", r),
                None => o.raw("first_disagreement_row", "null".to_owned()),
            };
        } else {
            o.raw("compared", "0".to_owned()).raw("agreements", "null".to_owned());
            o.raw("agreement_fraction", "null".to_owned());
        }
        say!(report, "{}", o.render(0));
    } else {
        say!(report, "rows: {rows}");
        say!(report, "fallbacks: {}", controller.fallbacks());
        match fraction {
            Some(f) => {
                say!(report, "agreement with the log's action column: {agreed} / {compared} ({:.4} %)", 100.0 * f);
                if let Some(r) = first_disagreement {
                    say!(report, "first disagreement: row {r}");
                }
            }
            None => say!(report, "agreement: the log has no action column"),
        }
        if let Some(p) = out {
            say!(report, "wrote {}", p.display());
        }
    }
    Ok(())
}

/// Arguments of `--simulate`.
pub struct SimulateArgs<'a> {
    /// Weights file.
    pub weights: &'a Path,
    /// Road class.
    pub road: RoadClass,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Recorded duration, s.
    pub duration_s: f64,
    /// Road seed.
    pub seed: u64,
    /// The coil's first-order lag, s (0: none).
    pub current_lag_s: f64,
    /// Where to write the closed-loop log.
    pub log_out: Option<&'a Path>,
    /// Print JSON.
    pub json: bool,
}

/// `--simulate`: the policy in mrd-core's closed loop at the file's control period, every
/// other parameter at its default.
pub fn simulate(a: &SimulateArgs<'_>, report: &mut Report) -> Result<(), CliError> {
    if let Some(p) = a.log_out {
        check_output("--log-out", p, &[("--weights", a.weights)])?;
    }
    let bytes = read_weights(a.weights)?;
    let policy = Model::load(&bytes, a.weights)?;
    require_observation_inputs(&policy, a.weights, "--simulate")?;
    let period = policy.control_period_s();
    let integrator = integrator_for_period(period).map_err(|e| {
        CliError::BadWeights(format!(
            "{}: control_period_s {period} s cannot drive the closed loop: {e}",
            a.weights.display()
        ))
    })?;
    let mut run = closed_loop_run(a.road, a.speed_mps, a.seed, period, a.current_lag_s).map_err(|e| {
        let flag = if e.field == "current_lag_s" { "--current-lag" } else { "--speed" };
        CliError::Usage(format!("{flag}: {e}"))
    })?;
    let steps = periods_in(a.duration_s, period);
    if steps == 0 {
        return Err(CliError::Usage(format!(
            "--duration: {} s is shorter than one control period ({period} s)",
            a.duration_s
        )));
    }
    if Some(policy.obs_scale()) != OBSERVATION_SCALE.get(..policy.n_inputs()) {
        warn!(
            report,
            "warning: {}: obs_scale {:?} differs from the env's {:?}; the policy sees other inputs than in training",
            a.weights.display(),
            policy.obs_scale(),
            OBSERVATION_SCALE.get(..policy.n_inputs())
        );
    }
    let max_current = MrDamperParams::default().max_current_a;
    if policy.levels_a().iter().any(|&l| l > max_current) {
        warn!(
            report,
            "warning: {}: levels above the damper's {max_current} A are clipped by the damper",
            a.weights.display()
        );
    }
    let mut log = match a.log_out {
        Some(p) => {
            let mut f = AtomicFile::create(p)?;
            f.write("# policy-runner --simulate: one row per decision (warm-up included); floats with 17 significant digits\n")?;
            f.write(&format!("time_s,run,{},action,current_a,force_n\n", OBSERVATION_COLUMNS.join(",")))?;
            Some(f)
        }
        None => None,
    };
    let label = format!("{}/{}/policy", a.road.letter(), a.seed);
    let mut controller = policy.controller();
    let mut line = String::new();
    let result = run_policy(&mut *controller, &mut run, steps, |s| {
        if let Some(f) = log.as_mut() {
            let m = &s.measurement;
            line.clear();
            line.push_str(&format!("{},{label},", sig17(s.time_s)));
            // Every observable, in the order of the header's OBSERVATION_COLUMNS.
            for x in crate::controller::raw_observation(m, s.previous_current_a) {
                line.push_str(&sig17(x));
                line.push(',');
            }
            line.push_str(&format!(
                "{},{},{}\n",
                s.decision.level,
                sig17(s.decision.current_a),
                sig17(s.record.damper_force_n),
            ));
            f.write(&line)?;
        }
        Ok::<(), CliError>(())
    });
    let summary = match result {
        Ok(s) => s,
        Err(PolicyRunError::Callback(e)) => return Err(e),
        Err(PolicyRunError::ClosedLoop(ClosedLoopError::Diverged { time_s })) => {
            return Err(CliError::Diverged(mrd_core::Diverged { what: "the closed loop", time_s }.to_string()))
        }
        Err(PolicyRunError::ClosedLoop(e)) => return Err(CliError::Diverged(e.to_string())),
    };
    if let Some(f) = log {
        f.commit()?;
    }
    let values = summary.metrics.summary();
    if a.json {
        let mut m = JsonObject::new();
        for (k, v) in SUMMARY_NAMES.iter().zip(values) {
            m.num(k, v);
        }
        m.int(SAMPLES_NAME, summary.metrics.samples());
        let mut o = JsonObject::new();
        o.str("controller", "policy")
            .str("weights", &a.weights.display().to_string())
            .str("road_class", &a.road.letter().to_string())
            .num("speed_mps", a.speed_mps)
            .num("duration_s", a.duration_s)
            .int("seed", a.seed)
            .num("current_lag_s", a.current_lag_s)
            .num("control_period_s", period)
            .int("substeps", u64::from(integrator.substeps))
            .int("warmup_steps", summary.warmup_steps)
            .raw("metrics", m.render(1))
            .int("decisions", summary.decisions)
            .int("fallbacks", summary.fallbacks);
        if let Some(p) = a.log_out {
            o.str("log_out", &p.display().to_string());
        }
        say!(report, "{}", o.render(0));
    } else {
        say!(
            report,
            "policy {} on ISO 8608 class {}, {} m/s, {} s after {} warm-up periods, seed {}",
            a.weights.display(),
            a.road.letter(),
            a.speed_mps,
            a.duration_s,
            summary.warmup_steps,
            a.seed
        );
        say!(report, "control_period_s: {} ({} substeps)", short(period), integrator.substeps);
        for (k, v) in SUMMARY_NAMES.iter().zip(values) {
            say!(report, "{k}: {}", short(v));
        }
        say!(report, "{SAMPLES_NAME}: {}", summary.metrics.samples());
        say!(report, "decisions: {}", summary.decisions);
        say!(report, "fallbacks: {}", summary.fallbacks);
        if let Some(p) = a.log_out {
            say!(report, "wrote {}", p.display());
        }
    }
    Ok(())
}

/// Latency of one model over the bench observations.
struct Timing {
    mean: f64,
    median: f64,
    best: f64,
    fallbacks: u64,
}

/// Per-decision timings of each model on `observations`, `iterations` decisions each, in
/// batches of 10 000 that alternate between the models, so that a slow spell of the machine
/// falls on all of them alike.
fn time_models(models: &[&Model<'_>], observations: &[Vec<f64>], iterations: u64) -> Vec<Timing> {
    const BATCH: u64 = 10_000;
    let mut controllers: Vec<_> = models.iter().map(|m| m.controller()).collect();
    let n: Vec<usize> = models.iter().map(|m| m.n_inputs()).collect();
    let mut checksum = 0usize;
    for (c, &n) in controllers.iter_mut().zip(&n) {
        for obs in observations.iter().cycle().take(10_000) {
            checksum = checksum.wrapping_add(c.decide(black_box(obs.get(..n).unwrap_or(obs))).level);
        }
    }
    let mut batch_ns: Vec<Vec<f64>> = vec![Vec::new(); models.len()];
    let mut total_ns = vec![0f64; models.len()];
    let mut done = 0u64;
    while done < iterations {
        let count = BATCH.min(iterations - done);
        for (k, (c, &n)) in controllers.iter_mut().zip(&n).enumerate() {
            let mut obs_iter = observations.iter().cycle().skip((done as usize) % observations.len().max(1));
            let t0 = Instant::now();
            for _ in 0..count {
                let obs = obs_iter.next().map(Vec::as_slice).unwrap_or(&[]);
                checksum = checksum.wrapping_add(black_box(c.decide(black_box(obs.get(..n).unwrap_or(obs)))).level);
            }
            let ns = t0.elapsed().as_nanos() as f64;
            total_ns[k] += ns;
            batch_ns[k].push(ns / count as f64);
        }
        done += count;
    }
    black_box(checksum);
    batch_ns
        .into_iter()
        .zip(total_ns)
        .zip(&controllers)
        .map(|((mut b, total), c)| {
            let mean = total / iterations as f64;
            b.sort_by(f64::total_cmp);
            let best = b.first().copied().unwrap_or(mean);
            let median = b.get(b.len() / 2).copied().unwrap_or(mean);
            Timing { mean, median, best, fallbacks: c.fallbacks() }
        })
        .collect()
}

fn describe(o: &mut JsonObject, path: &Path, model: &Model<'_>, file_bytes: usize) {
    o.str("weights", &path.display().to_string())
        .int("format_version", u64::from(model.version()))
        .int("file_bytes", file_bytes as u64)
        // Flash for the weights: the file itself where the runner reads it in place, and the
        // const arrays of the generated C (v2) on a 32-bit microcontroller.
        .int("flash_bytes_weights_in_place", file_bytes as u64)
        .str("layers", &model.layer_shape())
        .str("weight_type", &model.weight_types())
        .int("multiply_adds", model.multiply_adds() as u64)
        .int("ram_bytes_beyond_file", model.ram_bytes_beyond_file() as u64)
        .int("ram_bytes_sized_build", model.ram_bytes_sized_build() as u64)
        .int("scratch_bytes", model.scratch_bytes() as u64)
        .str("kernel", model.kernel_name());
    if let Some(c) = model.c_const_bytes() {
        o.int("flash_bytes_c_const_32bit", c as u64);
    }
}

/// `bench`: per-decision latency, one observation per call, of `weights` and (in the same run,
/// on the same observations) of `baseline`; the memory each holds.
pub fn bench(
    weights: &Path,
    baseline: Option<&Path>,
    iterations: u64,
    kernel: KernelChoice,
    json: bool,
    report: &mut Report,
) -> Result<(), CliError> {
    let bytes = read_weights(weights)?;
    let mut policy = Model::load(&bytes, weights)?;
    if let KernelChoice::Fixed(k) = kernel {
        policy.set_kernel(k);
    }
    let base_bytes = baseline.map(read_weights).transpose()?;
    let base = match (baseline, base_bytes.as_deref()) {
        (Some(p), Some(b)) => {
            let m = Model::load(b, p)?;
            if m.n_inputs() != policy.n_inputs() {
                return Err(CliError::BadWeights(format!(
                    "{}: the baseline has {} inputs, {} has {}",
                    p.display(),
                    m.n_inputs(),
                    weights.display(),
                    policy.n_inputs()
                )));
            }
            Some((p, m, b.len()))
        }
        _ => None,
    };
    // 1024 fixed pseudo-random observations within ±2 scales (and the limits).
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let observations: Vec<Vec<f64>> = (0..1024)
        .map(|_| {
            policy
                .obs_scale()
                .iter()
                .zip(policy.obs_limit())
                .map(|(&s, &lim)| ((next() * 4.0 - 2.0) * s).clamp(-lim, lim))
                .collect()
        })
        .collect();
    let (t, tb) = match &base {
        Some((_, m, _)) => {
            let mut ts = time_models(&[&policy, m], &observations, iterations).into_iter();
            (ts.next(), ts.next())
        }
        None => (time_models(&[&policy], &observations, iterations).into_iter().next(), None),
    };
    let t = t.ok_or_else(|| CliError::Io("bench: no timing".to_string()))?;
    if json {
        let mut o = JsonObject::new();
        describe(&mut o, weights, &policy, bytes.len());
        o.int("iterations", iterations)
            .num("ns_per_decision", t.mean)
            .num("ns_per_decision_median_batch", t.median)
            .num("ns_per_decision_best_batch", t.best)
            .num("decisions_per_s", 1e9 / t.mean)
            .int("fallbacks", t.fallbacks);
        if let (Some((p, m, len)), Some(tb)) = (&base, &tb) {
            let mut b = JsonObject::new();
            describe(&mut b, p, m, *len);
            b.num("ns_per_decision", tb.mean)
                .num("ns_per_decision_median_batch", tb.median)
                .num("ns_per_decision_best_batch", tb.best)
                .int("fallbacks", tb.fallbacks);
            o.raw("baseline", b.render(1)).num("latency_ratio_vs_baseline_median", t.median / tb.median);
        }
        say!(report, "{}", o.render(0));
    } else {
        for (path, model, len, t) in core::iter::once((weights, &policy, bytes.len(), &t))
            .chain(base.iter().zip(&tb).map(|((p, m, l), t)| (*p, m, *l, t)))
        {
            say!(
                report,
                "{} (v{}, {} bytes, {} {}, {} multiply-adds; RAM beyond the file {} bytes, of which scratch {})",
                path.display(),
                model.version(),
                len,
                model.layer_shape(),
                model.weight_types(),
                model.multiply_adds(),
                model.ram_bytes_beyond_file(),
                model.scratch_bytes()
            );
            if let Some(c) = model.c_const_bytes() {
                say!(
                    report,
                    "  flash: the file read in place {len} bytes; the generated C's const data on a 32-bit MCU {c} bytes (plus code)"
                );
            }
            say!(
                report,
                "  {iterations} decisions: {:.1} ns per decision (median batch {:.1} ns, best {:.1} ns), {:.0} decisions/s",
                t.mean,
                t.median,
                t.best,
                1e9 / t.mean
            );
        }
        if let Some(tb) = &tb {
            say!(report, "latency ratio (median batch) to the baseline: {:.3}", t.median / tb.median);
        }
    }
    Ok(())
}

/// `quantize`: the integer (v2) file of a v1 file, calibrated on the observations of a log.
pub fn quantize(weights: &Path, log: &Path, out: &Path, report: &mut Report) -> Result<(), CliError> {
    check_output("--out", out, &[("--weights", weights), ("--log", log)])?;
    let bytes = read_weights(weights)?;
    let Model::V1(policy) = Model::load(&bytes, weights)? else {
        return Err(CliError::BadWeights(format!("{}: already an integer (v2) file", weights.display())));
    };
    let text =
        std::fs::read_to_string(log).map_err(|e| CliError::Io(format!("{}: cannot read: {e}", log.display())))?;
    let mut columns: Option<LogColumns> = None;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line_kind(line) != LineKind::Content {
            continue;
        }
        let at = |e: crate::log::LogError| CliError::BadInput(format!("{}:{}: {e}", log.display(), k + 1));
        match &columns {
            None => columns = Some(LogColumns::parse_header(line).map_err(at)?),
            Some(c) => rows.push(c.parse_row(line).map_err(at)?.raw.get(..policy.n_inputs()).unwrap_or(&[]).to_vec()),
        }
    }
    let spec = crate::quantize::quantize_policy(&policy, &rows)
        .map_err(|e| CliError::BadInput(format!("{}: {e}", log.display())))?;
    let data = crate::quantize::encode_int_weights(&spec);
    IntPolicy::parse(&data).map_err(|e| CliError::BadWeights(format!("the quantised file would be refused: {e}")))?;
    let mut f = AtomicFile::create(out)?;
    f.write_bytes(&data)?;
    f.commit()?;
    say!(
        report,
        "wrote {} ({} bytes, v2 integer-only, calibrated on {} observations)",
        out.display(),
        data.len(),
        rows.len()
    );
    Ok(())
}

/// `emit-c`: `mrd_policy.h` and `mrd_policy.c` of a v2 file into `out_dir`.
pub fn emit_c(weights: &Path, out_dir: &Path, report: &mut Report) -> Result<(), CliError> {
    let bytes = read_weights(weights)?;
    let Model::V2(policy) = Model::load(&bytes, weights)? else {
        return Err(CliError::BadWeights(format!(
            "{}: emit-c needs an integer-only (v2) file; make one with `policy-runner quantize` or `mrd export --precision int8q`",
            weights.display()
        )));
    };
    if !out_dir.is_dir() {
        return Err(CliError::Usage(format!("--out: {} is not a directory", out_dir.display())));
    }
    let name = weights.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (h, c) = crate::emit_c::emit_c(&policy, &name);
    for (file, text) in [(crate::emit_c::HEADER_FILE, h), (crate::emit_c::SOURCE_FILE, c)] {
        let path = out_dir.join(file);
        check_output("--out", &path, &[("--weights", weights)])?;
        let mut f = AtomicFile::create(&path)?;
        f.write(&text)?;
        f.commit()?;
        say!(report, "wrote {}", path.display());
    }
    Ok(())
}
