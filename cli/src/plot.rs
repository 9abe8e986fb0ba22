//! `atoc plot`: learning curves from `<run>/metrics.jsonl` as a PNG: per-episode return and every
//! scenario metric against episodes (raw points faint, moving average bold), learner losses, and
//! per ΔQ batch the share of ΔQ > 0 and the attention's AUC before training on it. Given several
//! runs it draws one figure comparing them: per episode series, each run's moving average.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use plotters::prelude::*;

#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// Run directory holding metrics.jsonl; several draw one comparison figure (needs --out),
    /// each run labelled by its directory's name.
    #[arg(required = true, num_args = 1..)]
    pub run_dirs: Vec<PathBuf>,
    /// Output PNG (default `<run>/learning_curves.png`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Moving-average window in episodes.
    #[arg(long, default_value_t = 20)]
    pub window: usize,
    /// TTF font for labels (default: Noto Sans, built in).
    #[arg(long)]
    pub font: Option<PathBuf>,
}

/// Named series of (x, y) points.
type Series = BTreeMap<String, Vec<(f64, f64)>>;
/// One panel: series name, its points, the x-axis label.
type Panel<'a> = (&'a String, &'a Vec<(f64, f64)>, &'static str);

pub fn run(a: PlotArgs) -> Result<()> {
    anyhow::ensure!(a.window >= 1, "--window 0 is invalid: must be >= 1");
    let runs = a
        .run_dirs
        .iter()
        .map(|d| read_run(d))
        .collect::<Result<Vec<_>>>()?;
    register_font(a.font.as_deref())?;
    let out = match (&a.out, a.run_dirs.as_slice()) {
        (Some(o), _) => o.clone(),
        (None, [one]) => one.join("learning_curves.png"),
        (None, _) => bail!("--out is needed to compare {} runs", a.run_dirs.len()),
    };
    match runs.as_slice() {
        [(_, episodes, learner)] => draw(&out, episodes, learner, a.window)?,
        _ => draw_comparison(&out, &runs, a.window)?,
    }
    println!("wrote {}", out.display());
    Ok(())
}

/// A run's label (its directory's name), episode series and learner series.
fn read_run(dir: &Path) -> Result<(String, Series, Series)> {
    let path = dir.join("metrics.jsonl");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let (episodes, learner) = parse(&text);
    if episodes.is_empty() {
        bail!("{} has no episode lines yet", path.display());
    }
    let label = dir
        .file_name()
        .map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into());
    Ok((label, episodes, learner))
}

/// Episode series of the first team (x = episodes so far) and learner series (x = updates).
/// Lines that do not parse are skipped: a crash may have cut the last one.
fn parse(text: &str) -> (Series, Series) {
    let mut ep = Series::new();
    let mut lr = Series::new();
    let mut first_team: Option<String> = None;
    for v in text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
    {
        match v["kind"].as_str() {
            Some("episode") => {
                let team = v["team"].as_str().unwrap_or_default().to_string();
                if first_team.get_or_insert_with(|| team.clone()) != &team {
                    continue;
                }
                let x = v["episodes_total"].as_f64().unwrap_or(0.0);
                push(&mut ep, "return", x, &v["return"]);
                push(&mut ep, "comm_rate", x, &v["comm_rate"]);
                if let Some(m) = v["metrics"].as_object() {
                    for (k, y) in m {
                        push(&mut ep, k, x, y);
                    }
                }
            }
            Some("interval") => {
                let x = v["updates"].as_f64().unwrap_or(0.0);
                for k in ["critic_loss", "actor_loss", "q_mean", "attention_loss"] {
                    push(&mut lr, k, x, &v[k]);
                }
            }
            // The attention diagnostics: does communication help (ΔQ > 0), and does p know when?
            Some("delta_q") => {
                let x = v["updates"].as_f64().unwrap_or(0.0);
                for k in ["dq_positive", "auc_before", "dq_mean"] {
                    push(&mut lr, k, x, &v[k]);
                }
            }
            _ => {}
        }
    }
    (ep, lr)
}

fn push(s: &mut Series, k: &str, x: f64, y: &serde_json::Value) {
    if let Some(y) = y.as_f64().filter(|y| y.is_finite()) {
        s.entry(k.to_string()).or_default().push((x, y));
    }
}

fn moving_average(p: &[(f64, f64)], w: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(p.len());
    let mut sum = 0.0;
    for (i, &(x, y)) in p.iter().enumerate() {
        sum += y;
        if i >= w {
            sum -= p[i - w].1;
        }
        out.push((x, sum / (i + 1).min(w) as f64));
    }
    out
}

/// Registers the labels' font: `explicit` if given, else Noto Sans compiled into the binary.
fn register_font(explicit: Option<&Path>) -> Result<()> {
    let bytes: &'static [u8] = match explicit {
        // plotters keeps registered fonts for the whole process.
        Some(p) => Box::leak(
            std::fs::read(p)
                .with_context(|| format!("reading font {}", p.display()))?
                .into_boxed_slice(),
        ),
        None => ttf_noto_sans::REGULAR,
    };
    let name = explicit.map_or("the built-in Noto Sans".to_string(), |p| {
        p.display().to_string()
    });
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow::anyhow!("{name} is not a usable TTF font"))
}

fn draw(out: &Path, episodes: &Series, learner: &Series, window: usize) -> Result<()> {
    let panels: Vec<Panel> = episodes
        .iter()
        .map(|(k, v)| (k, v, "episodes"))
        .chain(
            learner
                .iter()
                .filter(|(_, v)| !v.is_empty())
                .map(|(k, v)| (k, v, "updates")),
        )
        .collect();
    let cols = 3;
    let rows = panels.len().div_ceil(cols);
    let root = BitMapBackend::new(out, (1500, 380 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    for (area, (name, pts, xlabel)) in root.split_evenly((rows, cols)).iter().zip(&panels) {
        draw_panel(area, name, pts, xlabel, window)?;
    }
    root.present()
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

/// One panel per episode series any run has; in each, every run's moving average in its colour.
fn draw_comparison(out: &Path, runs: &[(String, Series, Series)], window: usize) -> Result<()> {
    let names: std::collections::BTreeSet<&String> =
        runs.iter().flat_map(|(_, ep, _)| ep.keys()).collect();
    let cols = 3;
    let rows = names.len().div_ceil(cols);
    let root = BitMapBackend::new(out, (1500, 400 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    for (area, name) in root.split_evenly((rows, cols)).iter().zip(&names) {
        let lines: Vec<(&str, Vec<(f64, f64)>)> = runs
            .iter()
            .filter_map(|(label, ep, _)| {
                ep.get(*name)
                    .map(|p| (label.as_str(), moving_average(p, window)))
            })
            .collect();
        draw_lines(area, name, &lines)?;
    }
    root.present()
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    name: &str,
    lines: &[(&str, Vec<(f64, f64)>)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let all = || lines.iter().flat_map(|(_, p)| p.iter());
    let (x0, x1) = bounds(all().map(|p| p.0));
    let (y0, y1) = bounds(all().map(|p| p.1));
    let mut chart = ChartBuilder::on(area)
        .caption(name, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc("episodes")
        .x_labels(6)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    for (i, (label, pts)) in lines.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    name: &str,
    pts: &[(f64, f64)],
    xlabel: &str,
    window: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (x0, x1) = bounds(pts.iter().map(|p| p.0));
    let (y0, y1) = bounds(pts.iter().map(|p| p.1));
    let mut chart = ChartBuilder::on(area)
        .caption(name, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .x_labels(6)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    chart
        .draw_series(
            pts.iter()
                .map(|&(x, y)| Circle::new((x, y), 1, BLUE.mix(0.25).filled())),
        )
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    chart
        .draw_series(LineSeries::new(
            moving_average(pts, window),
            RED.stroke_width(2),
        ))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok(())
}

fn bounds(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    // A constant series (DDPG's comm_rate) gets a visible range: a pad of its spread alone would
    // label every tick with the same rounded value.
    let pad = if hi - lo > 1e-9 {
        (hi - lo) * 0.05
    } else {
        (lo.abs() * 0.1).max(0.5)
    };
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_pad_a_spread_and_widen_a_constant() {
        assert_eq!(bounds([0.0, 10.0].into_iter()), (-0.5, 10.5));
        assert_eq!(bounds([0.0, 0.0].into_iter()), (-0.5, 0.5));
        assert_eq!(bounds([-20.0].into_iter()), (-22.0, -18.0));
        assert_eq!(bounds(std::iter::empty()), (0.0, 1.0));
    }

    #[test]
    fn parses_episode_and_interval_lines_and_skips_a_cut_line() {
        let text = concat!(
            r#"{"kind":"episode","team":"agents","episodes_total":1,"return":-3.0,"comm_rate":0.5,"metrics":{"collisions":4.0}}"#,
            "\n",
            r#"{"kind":"episode","team":"prey","episodes_total":1,"return":9.0,"comm_rate":0.0,"metrics":{}}"#,
            "\n",
            r#"{"kind":"interval","updates":50,"critic_loss":0.25,"actor_loss":1.0,"q_mean":-2.0,"attention_loss":0.6}"#,
            "\n",
            r#"{"kind":"episode","team":"agents","episodes_tot"#,
        );
        let (ep, lr) = parse(text);
        assert_eq!(ep["return"], vec![(1.0, -3.0)]);
        assert_eq!(ep["collisions"], vec![(1.0, 4.0)]);
        assert_eq!(lr["critic_loss"], vec![(50.0, 0.25)]);
    }

    #[test]
    fn moving_average_uses_a_trailing_window() {
        let p: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, i as f64)).collect();
        let m = moving_average(&p, 2);
        assert_eq!(
            m.iter().map(|p| p.1).collect::<Vec<_>>(),
            vec![0.0, 0.5, 1.5, 2.5, 3.5]
        );
    }

    #[test]
    fn writes_a_png() {
        register_font(None).expect("the built-in font");
        let dir = tempfile::tempdir().unwrap();
        let mut ep = Series::new();
        ep.insert(
            "return".into(),
            (0..50).map(|i| (i as f64, -(50 - i) as f64)).collect(),
        );
        let out = dir.path().join("c.png");
        draw(&out, &ep, &Series::new(), 5).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
    }

    #[test]
    fn compares_several_runs_in_one_png_and_asks_for_out() {
        let dir = tempfile::tempdir().unwrap();
        let runs: Vec<PathBuf> = ["atoc", "ddpg"]
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let run = dir.path().join(name);
                std::fs::create_dir(&run).unwrap();
                let lines: String = (0..30)
                    .map(|i| {
                        format!(
                            "{{\"kind\":\"episode\",\"team\":\"agents\",\"episodes_total\":{i},\"return\":{},\"metrics\":{{\"collisions\":{k}}}}}\n",
                            -((30 - i + k) as f64)
                        )
                    })
                    .collect();
                std::fs::write(run.join("metrics.jsonl"), lines).unwrap();
                run
            })
            .collect();
        let args = |out: Option<PathBuf>| PlotArgs {
            run_dirs: runs.clone(),
            out,
            window: 5,
            font: None,
        };
        let e = run(args(None)).unwrap_err();
        assert!(e.to_string().contains("--out"), "{e}");
        let out = dir.path().join("cmp.png");
        run(args(Some(out.clone()))).unwrap();
        assert_eq!(&std::fs::read(&out).unwrap()[1..4], b"PNG");
    }
}
