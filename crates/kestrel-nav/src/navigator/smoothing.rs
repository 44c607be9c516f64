//! The smoothing log: the nodes of the fixed-interval (Rauch-Tung-Striebel)
//! smoother the batch run replays after the forward pass.
//!
//! A node is the corrected nominal state at a GNSS epoch or after every ten
//! covariance propagations; one RTS step (the accumulated transition
//! `Phi` between nodes, the filtered and predicted covariances) links
//! consecutive nodes (Rauch, Tung & Striebel 1965; Groves 2013, §3.4.2).
//! The error state is zero after every closed-loop reset, so the smoothed
//! correction of a node is injected into its nominal state. A reset that is
//! not a linear function of the error state (a heading set from the course or
//! the yaw estimator) closes the current segment on that epoch's GNSS update
//! at the old heading (computed on a copy of the filter), so the segment
//! ends on a filtered, consistent node: each segment is smoothed on its own,
//! and the output covers all of them. In a segment that began with the
//! heading unknown only velocity and position take the smoothed correction
//! (smoothing across an unknown heading spreads the mis-rotated
//! accelerations into tilt and sensor errors over the whole segment);
//! attitude and sensor errors stay as filtered, with the heading sigma of an
//! unknown heading.

use kestrel_estimate::{ErrorInjection, RtsLog, RtsStep};
use nalgebra::{SMatrix, SVector, Vector3};

use super::core::Nominal;
use crate::error::NavError;
use crate::integrator::SolutionRecord;
use crate::mechanization::NavState;

/// One segment's log.
pub(crate) struct Segment<const N: usize> {
    pub(crate) log: RtsLog<f64, N>,
    pub(crate) nodes: Vec<(NavState, Vector3<f64>, Vector3<f64>)>,
    phi: SMatrix<f64, N, N>,
    p_start: SMatrix<f64, N, N>,
    pub(crate) count: usize,
    /// Whether the heading was known over this segment.
    heading_known: bool,
    /// The last node's filtered covariance, once the segment is finished.
    p_final: Option<SMatrix<f64, N, N>>,
}

impl<const N: usize> Segment<N> {
    fn new(heading_known: bool) -> Self {
        Self {
            log: RtsLog::new(),
            nodes: Vec::new(),
            phi: SMatrix::identity(),
            p_start: SMatrix::zeros(),
            count: 0,
            heading_known,
            p_final: None,
        }
    }
}

/// The smoother's nodes over the whole run, in segments.
pub(crate) struct Smoother<const N: usize> {
    pub(crate) cur: Segment<N>,
    done: Vec<Segment<N>>,
}

impl<const N: usize> Smoother<N> {
    /// A smoother whose first segment starts with the heading known or not.
    pub(crate) fn new(heading_known: bool) -> Self {
        Self {
            cur: Segment::new(heading_known),
            done: Vec::new(),
        }
    }

    /// Open a node at the current corrected state.
    pub(crate) fn start(
        &mut self,
        nav: &NavState,
        gb: &Vector3<f64>,
        ab: &Vector3<f64>,
        p: &SMatrix<f64, N, N>,
    ) {
        let s = &mut self.cur;
        s.nodes.push((*nav, *gb, *ab));
        s.p_start = *p;
        s.phi = SMatrix::identity();
        s.count = 0;
    }

    /// Accumulate one covariance propagation's transition.
    pub(crate) fn accumulate(&mut self, phi: &SMatrix<f64, N, N>) {
        self.cur.phi = phi * self.cur.phi;
        self.cur.count += 1;
    }

    /// Close the open node's step with the predicted covariance.
    pub(crate) fn close(&mut self, p_pred: &SMatrix<f64, N, N>) {
        let s = &mut self.cur;
        if s.nodes.is_empty() {
            return;
        }
        s.log.push(RtsStep {
            x_filt: SVector::zeros(),
            p_filt: s.p_start,
            cross: s.p_start * s.phi.transpose(),
            x_pred: SVector::zeros(),
            p_pred: *p_pred,
            injected: SVector::zeros(),
        });
    }

    /// Record the correction injected at the latest node.
    pub(crate) fn record_injection(&mut self, dx: &SVector<f64, N>) {
        self.cur.log.record_injection(dx);
    }

    /// A non-linear reset: the current segment ends at `nav` (the state after
    /// the update of the fix at which the reset happened, at the old heading,
    /// whose correction the log has recorded) and a new, empty one begins.
    pub(crate) fn break_segment(
        &mut self,
        nav: &NavState,
        gb: &Vector3<f64>,
        ab: &Vector3<f64>,
        p: &SMatrix<f64, N, N>,
        heading_known_after: bool,
    ) {
        let mut s = std::mem::replace(&mut self.cur, Segment::new(heading_known_after));
        if s.nodes.is_empty() {
            return;
        }
        if s.nodes.len() == s.log.len() {
            // The last step was closed: this state is the segment's last node.
            s.nodes.push((*nav, *gb, *ab));
            s.log.finish(SVector::zeros(), *p);
            s.p_final = Some(*p);
        } else {
            // The last node is open: it ends the segment as it was filtered.
            s.log.finish(SVector::zeros(), s.p_start);
            s.p_final = Some(s.p_start);
        }
        if s.nodes.len() >= 2 {
            self.done.push(s);
        }
    }

    /// Nodes in the open segment.
    pub(crate) fn open_nodes(&self) -> usize {
        self.cur.nodes.len()
    }

    /// Finish the open segment at the final state and smooth every segment.
    pub(crate) fn finish(
        mut self,
        nav: &NavState,
        gb: &Vector3<f64>,
        ab: &Vector3<f64>,
        p: &SMatrix<f64, N, N>,
        lever: &Vector3<f64>,
    ) -> Result<Vec<SolutionRecord>, NavError> {
        if !self.cur.nodes.is_empty() {
            self.close(p);
            self.start(nav, gb, ab, p);
            self.cur.log.finish(SVector::zeros(), *p);
            self.cur.p_final = Some(*p);
            let s = std::mem::replace(&mut self.cur, Segment::new(true));
            self.done.push(s);
        }
        let mut out = Vec::new();
        for seg in &self.done {
            let smoothed = seg.log.smooth().map_err(|e| NavError::Filter {
                t: nav.t,
                source: e,
            })?;
            let last = seg.log.steps().len();
            for (k, ((nav, gb, ab), (dx, p))) in seg.nodes.iter().zip(&smoothed).enumerate() {
                let (mut nav, mut gb, mut ab) = (*nav, *gb, *ab);
                let mut dx = *dx;
                // Across an unknown heading the mis-rotated accelerations
                // are smoothed into tilt and sensor errors over the whole
                // segment: only velocity and position take the smoothed
                // correction; attitude and sensor errors stay as filtered.
                let filtered = match (seg.log.steps().get(k), &seg.p_final) {
                    (Some(step), _) => Some(step.p_filt),
                    (None, Some(pf)) if k == last => Some(*pf),
                    _ => None,
                };
                if !seg.heading_known {
                    for i in (0..3).chain(9..N) {
                        dx[i] = 0.0;
                    }
                }
                let mut nominal = Nominal::<N> {
                    nav: &mut nav,
                    gyro_bias: &mut gb,
                    accel_bias: &mut ab,
                    scale: None,
                    odo_scale: None,
                };
                nominal.inject(&dx);
                let mut r = super::core::record_from::<N>(&nav, p, &gb, &ab, lever);
                if !seg.heading_known {
                    if let Some(pf) = filtered {
                        r.sd_att = super::core::record_from::<N>(&nav, &pf, &gb, &ab, lever).sd_att;
                    }
                    r.sd_att[2] = super::core::UNKNOWN_HEADING_SIGMA;
                }
                // A segment's first node repeats the time of the previous
                // segment's last (the epoch of the reset): keep the later,
                // the state after the reset.
                if out.last().is_some_and(|q: &SolutionRecord| q.t == r.t) {
                    out.pop();
                }
                out.push(r);
            }
        }
        Ok(out)
    }
}
