//! `kestrel.signal`: designs in scipy's layout, the streaming multi-channel
//! prefilter, frequency response, zero-phase filtering, Welch and Allan.

use kestrel_signal::design::{BandType, Window, bessel, butter, cheby1, firwin, moving_average};
use kestrel_signal::spec::SPEC_GRAMMAR;
use kestrel_signal::{
    Biquad, PrefilterSpec, SignalError, SignalFilter, SosBank, filtfilt_padlen_fir,
    filtfilt_padlen_sos,
};
use numpy::ndarray::Array2;
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::err;

/// What a spec designs: second-order sections or FIR taps (`None` for the
/// specs without either, `none` and `ema`).
pub(crate) enum Coefficients {
    /// Sections `[b0, b1, b2, 1, a1, a2]`.
    Sos(Vec<[f64; 6]>),
    /// FIR taps.
    Taps(Vec<f64>),
    /// `none` or `ema`.
    Other,
}

/// The coefficients of a parsed spec at sample rate `fs`.
pub(crate) fn coefficients(spec: &PrefilterSpec, fs: f64) -> Result<Coefficients, SignalError> {
    let lp = BandType::Lowpass;
    Ok(match *spec {
        PrefilterSpec::Butter { order, cutoff_hz } => {
            Coefficients::Sos(butter(order, &[cutoff_hz], lp, fs)?.sos().to_vec())
        }
        PrefilterSpec::Cheby1 {
            order,
            ripple_db,
            cutoff_hz,
        } => Coefficients::Sos(
            cheby1(order, ripple_db, &[cutoff_hz], lp, fs)?
                .sos()
                .to_vec(),
        ),
        PrefilterSpec::Bessel { order, cutoff_hz } => {
            Coefficients::Sos(bessel(order, &[cutoff_hz], lp, fs)?.sos().to_vec())
        }
        PrefilterSpec::Fir {
            taps,
            cutoff_hz,
            window,
        } => Coefficients::Taps(firwin(taps, &[cutoff_hz], lp, window, fs)?.taps().to_vec()),
        PrefilterSpec::MovingAverage { len } => {
            Coefficients::Taps(moving_average(len, fs)?.taps().to_vec())
        }
        _ => {
            // Validate the parameters (e.g. an ema cutoff) against fs.
            spec.build::<f64>(fs)?;
            Coefficients::Other
        }
    })
}

fn sos_array<'py>(py: Python<'py>, sos: &[[f64; 6]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = sos.iter().flatten().copied().collect();
    // n x 6 by construction.
    match Array2::from_shape_vec((sos.len(), 6), flat) {
        Ok(a) => a.into_pyarray(py),
        Err(_) => PyArray2::zeros(py, [0, 6], false),
    }
}

fn parse_spec(spec: &str) -> PyResult<PrefilterSpec> {
    PrefilterSpec::parse(spec).map_err(err)
}

/// Design a filter: `butter`, `cheby1`, `bessel` give second-order sections
/// (n_sections x 6, scipy's `output='sos'`); `fir` (window method) and `ma`
/// give taps.
#[pyfunction]
#[pyo3(signature = (family, *, fs, order=None, cutoff=None, band="lowpass", ripple=None, taps=None, window="hamming"))]
#[allow(clippy::too_many_arguments)]
fn design<'py>(
    py: Python<'py>,
    family: &str,
    fs: f64,
    order: Option<usize>,
    cutoff: Option<Vec<f64>>,
    band: &str,
    ripple: Option<f64>,
    taps: Option<usize>,
    window: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let fam = family.trim().to_ascii_lowercase();
    let band_t = BandType::parse(band).map_err(err)?;
    let need_order = || {
        order.ok_or_else(|| crate::KestrelError::new_err(format!("design '{fam}' needs order=")))
    };
    let cut = || {
        cutoff.clone().ok_or_else(|| {
            crate::KestrelError::new_err(format!("design '{fam}' needs cutoff= (Hz)"))
        })
    };
    let out = match fam.as_str() {
        "butter" => sos_array(
            py,
            butter(need_order()?, &cut()?, band_t, fs)
                .map_err(err)?
                .sos(),
        ),
        "bessel" => sos_array(
            py,
            bessel(need_order()?, &cut()?, band_t, fs)
                .map_err(err)?
                .sos(),
        ),
        "cheby1" => {
            let rp = ripple.ok_or_else(|| {
                crate::KestrelError::new_err("design 'cheby1' needs ripple= (dB)")
            })?;
            sos_array(
                py,
                cheby1(need_order()?, rp, &cut()?, band_t, fs)
                    .map_err(err)?
                    .sos(),
            )
        }
        "fir" => {
            let n = taps.or(order).ok_or_else(|| {
                crate::KestrelError::new_err("design 'fir' needs taps= (the number of taps)")
            })?;
            let w = Window::parse(window).map_err(err)?;
            let d = firwin(n, &cut()?, band_t, w, fs).map_err(err)?;
            return Ok(PyArray1::from_slice(py, d.taps()).into_any());
        }
        "ma" => {
            let n = taps.or(order).ok_or_else(|| {
                crate::KestrelError::new_err("design 'ma' needs taps= (the window length)")
            })?;
            let d = moving_average(n, fs).map_err(err)?;
            return Ok(PyArray1::from_slice(py, d.taps()).into_any());
        }
        other => {
            return Err(crate::KestrelError::new_err(format!(
                "unknown design family '{other}': expected butter, cheby1, bessel, fir or ma"
            )));
        }
    };
    Ok(out.into_any())
}

/// The sections (n x 6) or taps of a prefilter spec at `fs`; `None` for
/// `none` and `ema`.
#[pyfunction]
fn spec_coefficients<'py>(
    py: Python<'py>,
    spec: &str,
    fs: f64,
) -> PyResult<Option<Bound<'py, PyAny>>> {
    Ok(match coefficients(&parse_spec(spec)?, fs).map_err(err)? {
        Coefficients::Sos(s) => Some(sos_array(py, &s).into_any()),
        Coefficients::Taps(t) => Some(PyArray1::from_vec(py, t).into_any()),
        Coefficients::Other => None,
    })
}

/// A spec in its canonical form (`BUTTER:2:10.0` -> `butter:2:10`).
#[pyfunction]
fn normalize_spec(spec: &str) -> PyResult<String> {
    Ok(parse_spec(spec)?.to_string())
}

/// The prefilter spec grammar.
#[pyfunction]
fn spec_grammar() -> &'static str {
    SPEC_GRAMMAR
}

/// One IIR design over `C` channels in lockstep, for `C` = 1..=8.
#[derive(Clone)]
enum Bank {
    C1(SosBank<f64, 1>),
    C2(SosBank<f64, 2>),
    C3(SosBank<f64, 3>),
    C4(SosBank<f64, 4>),
    C5(SosBank<f64, 5>),
    C6(SosBank<f64, 6>),
    C7(SosBank<f64, 7>),
    C8(SosBank<f64, 8>),
}

macro_rules! each_bank {
    ($bank:expr, $b:ident, $c:ident => $body:expr) => {
        match $bank {
            Bank::C1($b) => {
                const $c: usize = 1;
                $body
            }
            Bank::C2($b) => {
                const $c: usize = 2;
                $body
            }
            Bank::C3($b) => {
                const $c: usize = 3;
                $body
            }
            Bank::C4($b) => {
                const $c: usize = 4;
                $body
            }
            Bank::C5($b) => {
                const $c: usize = 5;
                $body
            }
            Bank::C6($b) => {
                const $c: usize = 6;
                $body
            }
            Bank::C7($b) => {
                const $c: usize = 7;
                $body
            }
            Bank::C8($b) => {
                const $c: usize = 8;
                $body
            }
        }
    };
}

impl Bank {
    fn new(sections: &[Biquad<f64>], channels: usize) -> Result<Option<Self>, SignalError> {
        Ok(Some(match channels {
            1 => Bank::C1(SosBank::new(sections)?),
            2 => Bank::C2(SosBank::new(sections)?),
            3 => Bank::C3(SosBank::new(sections)?),
            4 => Bank::C4(SosBank::new(sections)?),
            5 => Bank::C5(SosBank::new(sections)?),
            6 => Bank::C6(SosBank::new(sections)?),
            7 => Bank::C7(SosBank::new(sections)?),
            8 => Bank::C8(SosBank::new(sections)?),
            _ => return Ok(None),
        }))
    }

    /// Filter frame-major samples in place (`data.len()` is a multiple of C).
    fn process(&mut self, data: &mut [f64]) {
        each_bank!(self, b, C => {
            let (frames, _) = data.as_chunks_mut::<C>();
            b.process_frames(frames);
        })
    }

    fn reset(&mut self) {
        each_bank!(self, b, C => {
            let _ = C;
            b.reset();
        })
    }

    fn settle(&mut self, x0: &[f64]) {
        each_bank!(self, b, C => {
            let mut v = [0.0; C];
            v.copy_from_slice(&x0[..C]);
            b.settle(v);
        })
    }
}

/// How a [`Prefilter`] runs its channels.
enum Engine {
    /// An IIR design on up to 8 channels: one [`SosBank`] (SIMD across channels).
    Bank(Bank),
    /// Any spec, one filter per channel, each over its column.
    /// (In a mutex only to make the class `Sync`, as pyo3 requires; it is
    /// reached through `get_mut`, never locked.)
    PerChannel {
        filters: std::sync::Mutex<Vec<Box<dyn SignalFilter<f64> + Send>>>,
        column: Vec<f64>,
    },
}

/// A streaming prefilter over `channels` channels: `process(block)` on
/// `(n, channels)` float64 blocks keeps the state between calls.
#[pyclass(module = "kestrel._kestrel")]
pub struct Prefilter {
    engine: Engine,
    channels: usize,
    spec: PrefilterSpec,
    fs: f64,
}

impl Prefilter {
    fn check_block(&self, shape: &[usize]) -> PyResult<usize> {
        match *shape {
            [n, c] if c == self.channels => Ok(n),
            [n] if self.channels == 1 => Ok(n),
            _ => Err(crate::KestrelError::new_err(format!(
                "block of shape {shape:?}: expected (n, {}) (one column per channel)",
                self.channels
            ))),
        }
    }

    /// Filter `input` into `out` (same length); false (and the state as it
    /// was) when the input holds a NaN or infinity. The bank copies, checks
    /// and filters chunk by chunk, so that each chunk is filtered while it
    /// is in cache.
    fn run_checked(&mut self, input: &[f64], out: &mut [f64]) -> bool {
        let c = self.channels;
        if let Engine::Bank(bank) = &mut self.engine {
            let before = bank.clone();
            let chunk = 2048 * c;
            for (src, dst) in input.chunks(chunk).zip(out.chunks_mut(chunk)) {
                let mut finite = true;
                for (d, s) in dst.iter_mut().zip(src) {
                    *d = *s;
                    finite &= s.is_finite();
                }
                if !finite {
                    *bank = before;
                    return false;
                }
                bank.process(dst);
            }
            return true;
        }
        if input.iter().any(|v| !v.is_finite()) {
            return false;
        }
        out.copy_from_slice(input);
        self.run(out);
        true
    }

    fn run(&mut self, data: &mut [f64]) {
        let c = self.channels;
        match &mut self.engine {
            Engine::Bank(b) => b.process(data),
            Engine::PerChannel { filters, column } => {
                let filters = filters.get_mut().unwrap_or_else(|e| e.into_inner());
                let n = data.len() / c;
                column.resize(n, 0.0);
                for (k, f) in filters.iter_mut().enumerate() {
                    for (i, v) in column.iter_mut().enumerate() {
                        *v = data[i * c + k];
                    }
                    f.process_block(column);
                    for (i, v) in column.iter().enumerate() {
                        data[i * c + k] = *v;
                    }
                }
            }
        }
    }
}

#[pymethods]
impl Prefilter {
    /// `Prefilter(spec, fs, channels=1)`: the spec (`butter:4:10`, ...) at
    /// sample rate `fs` (Hz) on `channels` channels.
    #[new]
    #[pyo3(signature = (spec, fs, channels=1))]
    fn new(spec: &str, fs: f64, channels: usize) -> PyResult<Self> {
        if channels == 0 || channels > 4096 {
            return Err(crate::KestrelError::new_err(format!(
                "invalid channels = {channels}: expected 1 to 4096"
            )));
        }
        let parsed = parse_spec(spec)?;
        let coef = coefficients(&parsed, fs).map_err(err)?;
        let bank = match &coef {
            Coefficients::Sos(sos) => {
                let sections: Vec<Biquad<f64>> = sos
                    .iter()
                    .map(|r| Biquad::from_sos_row(*r))
                    .collect::<Result<_, _>>()
                    .map_err(err)?;
                Bank::new(&sections, channels).map_err(err)?
            }
            _ => None,
        };
        let engine = match bank {
            Some(b) => Engine::Bank(b),
            None => Engine::PerChannel {
                filters: std::sync::Mutex::new(
                    (0..channels)
                        .map(|_| parsed.build::<f64>(fs))
                        .collect::<Result<_, _>>()
                        .map_err(err)?,
                ),
                column: Vec::new(),
            },
        };
        Ok(Self {
            engine,
            channels,
            spec: parsed,
            fs,
        })
    }

    /// Filter a block of shape `(n, channels)` (or `(n,)` with one channel)
    /// and return the filtered block (a new array); the state carries over to
    /// the next call. The GIL is released while filtering.
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        block: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let shape = block.shape().to_vec();
        self.check_block(&shape)?;
        let input = block.as_slice()?;
        let out = PyArray1::<f64>::zeros(py, [input.len()], false);
        let ok = {
            let mut rw = out.readwrite();
            let data = rw.as_slice_mut()?;
            py.detach(|| self.run_checked(input, data))
        };
        if !ok {
            return Err(crate::KestrelError::new_err(
                "invalid input: the block contains NaN or infinity",
            ));
        }
        Ok(out.reshape(shape)?.into_any())
    }

    /// Return every channel to the zero state.
    fn reset(&mut self) {
        match &mut self.engine {
            Engine::Bank(b) => b.reset(),
            Engine::PerChannel { filters, .. } => filters
                .get_mut()
                .unwrap_or_else(|e| e.into_inner())
                .iter_mut()
                .for_each(|f| f.reset()),
        }
    }

    /// Set each channel to its steady state for a constant input: `x0` is a
    /// scalar (all channels) or one value per channel (e.g. the first frame).
    fn settle(&mut self, x0: &Bound<'_, PyAny>) -> PyResult<()> {
        let v: Vec<f64> = match x0.extract::<f64>() {
            Ok(s) => vec![s; self.channels],
            Err(_) => x0.extract::<Vec<f64>>().or_else(|_| {
                let a: PyReadonlyArray1<'_, f64> = x0.extract()?;
                Ok::<_, PyErr>(a.as_slice()?.to_vec())
            })?,
        };
        if v.len() != self.channels {
            return Err(crate::KestrelError::new_err(format!(
                "settle: {} values for {} channels",
                v.len(),
                self.channels
            )));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(crate::KestrelError::new_err(
                "invalid input: settle value is NaN or infinity",
            ));
        }
        match &mut self.engine {
            Engine::Bank(b) => b.settle(&v),
            Engine::PerChannel { filters, .. } => {
                let filters = filters.get_mut().unwrap_or_else(|e| e.into_inner());
                for (f, x) in filters.iter_mut().zip(&v) {
                    f.settle(*x);
                }
            }
        }
        Ok(())
    }

    /// The spec in canonical form.
    #[getter]
    fn spec(&self) -> String {
        self.spec.to_string()
    }

    /// Sample rate (Hz).
    #[getter]
    fn fs(&self) -> f64 {
        self.fs
    }

    /// Number of channels.
    #[getter]
    fn channels(&self) -> usize {
        self.channels
    }

    /// `"bank"` (one IIR design over the channels in lockstep) or
    /// `"per-channel"`.
    #[getter]
    fn engine(&self) -> &'static str {
        match self.engine {
            Engine::Bank(_) => "bank",
            Engine::PerChannel { .. } => "per-channel",
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "Prefilter('{}', fs={}, channels={})",
            self.spec, self.fs, self.channels
        )
    }
}

/// Frequency response of a spec at `fs` at the frequencies `freqs` (Hz, 0 to
/// fs/2): the same columns as `kestrel response --json`, plus the complex `h`.
#[pyfunction]
fn response<'py>(
    py: Python<'py>,
    spec: &str,
    fs: f64,
    freqs: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    if !(fs > 0.0 && fs.is_finite()) {
        return Err(crate::KestrelError::new_err(format!(
            "invalid fs {fs}: expected a finite sample rate > 0 Hz"
        )));
    }
    let filter = parse_spec(spec)?.build::<f64>(fs).map_err(err)?;
    let freqs = freqs.as_slice()?;
    if let Some(bad) = freqs.iter().find(|f| !(**f >= 0.0 && **f <= fs / 2.0)) {
        return Err(crate::KestrelError::new_err(format!(
            "invalid frequency {bad} Hz: expected 0..={} Hz (fs/2)",
            fs / 2.0
        )));
    }
    let n = freqs.len();
    let (mut mag, mut db, mut ph, mut gd) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let mut h = Vec::with_capacity(n);
    for f in freqs {
        let r = filter.frequency_response(f / fs);
        let m = r.norm();
        mag.push(m);
        db.push(20.0 * m.max(1e-15).log10());
        ph.push(r.arg());
        gd.push(filter.group_delay(f / fs));
        h.push(numpy::Complex64::new(r.re, r.im));
    }
    let d = PyDict::new(py);
    d.set_item("f", PyArray1::from_slice(py, freqs))?;
    d.set_item("h", PyArray1::from_vec(py, h))?;
    d.set_item("mag", PyArray1::from_vec(py, mag))?;
    d.set_item("mag_db", PyArray1::from_vec(py, db))?;
    d.set_item("phase_rad", PyArray1::from_vec(py, ph))?;
    let gd_s: Vec<f64> = gd.iter().map(|g| g / fs).collect();
    d.set_item("group_delay_samples", PyArray1::from_vec(py, gd))?;
    d.set_item("group_delay_s", PyArray1::from_vec(py, gd_s))?;
    Ok(d)
}

/// Zero-phase filtering of `x` (`(n,)` or `(n, channels)`, along axis 0) with
/// the spec at `fs`: scipy's `sosfiltfilt` / `filtfilt` with `padtype='odd'`
/// and their default `padlen` unless given.
#[pyfunction]
#[pyo3(signature = (spec, fs, x, padlen=None))]
fn filtfilt<'py>(
    py: Python<'py>,
    spec: &str,
    fs: f64,
    x: PyReadonlyArrayDyn<'py, f64>,
    padlen: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let parsed = parse_spec(spec)?;
    let pad = match padlen {
        Some(p) => p,
        None => match coefficients(&parsed, fs).map_err(err)? {
            Coefficients::Sos(s) => filtfilt_padlen_sos(&s),
            Coefficients::Taps(t) => filtfilt_padlen_fir(t.len()),
            // ema: first order, scipy's 3 max(len(a), len(b)); none: nothing.
            Coefficients::Other if matches!(parsed, PrefilterSpec::None) => 0,
            Coefficients::Other => 6,
        },
    };
    let shape = x.shape().to_vec();
    let (n, c) = match *shape {
        [n] => (n, 1),
        [n, c] => (n, c),
        _ => {
            return Err(crate::KestrelError::new_err(format!(
                "x of shape {shape:?}: expected (n,) or (n, channels)"
            )));
        }
    };
    let data = x.as_slice()?;
    let mut filter = parsed.build::<f64>(fs).map_err(err)?;
    let out = py.detach(|| -> Result<Vec<f64>, SignalError> {
        let mut out = vec![0.0; n * c];
        let mut col = Vec::with_capacity(n);
        for k in 0..c {
            col.clear();
            col.extend((0..n).map(|i| data[i * c + k]));
            let y = kestrel_signal::filtfilt(filter.as_mut(), &col, pad)?;
            for (i, v) in y.into_iter().enumerate() {
                out[i * c + k] = v;
            }
        }
        Ok(out)
    });
    let out = out.map_err(err)?;
    Ok(PyArray1::from_vec(py, out).reshape(shape)?.into_any())
}

/// Two arrays (`(f, Pxx)`, `(tau, adev)`).
type Pair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// Welch PSD (periodic Hann window, 50 % overlap, mean removed per
/// segment): `(f, Pxx)` as scipy's `welch(x, fs, nperseg=nperseg)`.
#[pyfunction]
#[pyo3(signature = (x, fs, nperseg=256))]
fn welch<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    fs: f64,
    nperseg: usize,
) -> PyResult<Pair<'py>> {
    let data = x.as_slice()?;
    let p = py
        .detach(|| kestrel_signal::analysis::welch(data, fs, nperseg))
        .map_err(err)?;
    Ok((
        PyArray1::from_vec(py, p.freqs),
        PyArray1::from_vec(py, p.density),
    ))
}

/// Overlapping Allan deviation of rate samples at period `tau0` (s), for
/// cluster sizes 1, 2, 4, ... up to N/4: `(tau, adev)`.
#[pyfunction]
fn allan<'py>(py: Python<'py>, rate: PyReadonlyArray1<'py, f64>, tau0: f64) -> PyResult<Pair<'py>> {
    let data = rate.as_slice()?;
    let c = py
        .detach(|| kestrel_signal::analysis::allan(data, tau0))
        .map_err(err)?;
    Ok((
        PyArray1::from_vec(py, c.tau),
        PyArray1::from_vec(py, c.adev),
    ))
}

/// Group delay of a spec at its cutoff (or 1 Hz), in ms (the `delay[ms]`
/// column of `kestrel compare`).
#[pyfunction]
pub(crate) fn delay_ms(spec: &str, fs: f64) -> PyResult<f64> {
    let p = parse_spec(spec)?;
    let f = p.build::<f64>(fs).map_err(err)?;
    let fc = p.cutoff_hz().unwrap_or(1.0);
    Ok(f.group_delay(fc / fs) / fs * 1000.0)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Prefilter>()?;
    m.add_function(wrap_pyfunction!(design, m)?)?;
    m.add_function(wrap_pyfunction!(spec_coefficients, m)?)?;
    m.add_function(wrap_pyfunction!(normalize_spec, m)?)?;
    m.add_function(wrap_pyfunction!(spec_grammar, m)?)?;
    m.add_function(wrap_pyfunction!(response, m)?)?;
    m.add_function(wrap_pyfunction!(filtfilt, m)?)?;
    m.add_function(wrap_pyfunction!(welch, m)?)?;
    m.add_function(wrap_pyfunction!(allan, m)?)?;
    m.add_function(wrap_pyfunction!(delay_ms, m)?)?;
    Ok(())
}
