//! The parts of the optimal control problem (Sec. IV) that depend on the current state but not
//! on the prediction model: control bounds (24)-(25) at the current speed and the drivable tube
//! (27) timed from the current position and speed.

use crate::config::OcpConfig;
use crate::qp::{QpData, TUBE_OFF};
use kmpc_vehicle::params::ActuatorParams;
use kmpc_vehicle::scenario::{DoubleLaneChange, Gate};
use kmpc_vehicle::vehicle::{State, U, X};

/// State-dependent bounds of the shared OCP for one scenario.
#[derive(Debug, Clone, Copy)]
pub struct OcpBounds {
    ocp: OcpConfig,
    gates: [Gate; 2],
    actuator: ActuatorParams,
}

impl OcpBounds {
    /// Bounds for `scenario` with the vehicle's actuator limits.
    pub fn new(ocp: OcpConfig, scenario: &DoubleLaneChange, actuator: ActuatorParams) -> Self {
        Self {
            ocp,
            gates: scenario.gates(),
            actuator,
        }
    }

    /// Switches to the gates of `scenario` (the rest does not depend on it).
    pub fn set_scenario(&mut self, scenario: &DoubleLaneChange) {
        self.gates = scenario.gates();
    }

    /// Fills the control bounds, the tube bands and the current speed of `data` from `xi`.
    ///
    /// Control bounds: `|delta_f| <= delta_max` (24) and `a_x,min(U_c) <= a_x <= a_x,max(U_c)`
    /// (25), the a_x limits evaluated at the current speed for the whole horizon.
    ///
    /// Tube (27): step `k` (time `k dt`) is inside gate `i`'s window when
    /// `(x_lo,i - pad - x_c)/U_c <= k dt <= (x_hi,i + pad - x_c)/U_c`; there the band is the gate's
    /// band narrowed by the margin on both sides.
    pub fn fill(&self, xi: &State, data: &mut QpData) {
        let u_c = xi[U].max(self.ocp.u_min);
        let a = &self.actuator;
        data.u_lo = [a.ax_min(u_c), -a.delta_max];
        data.u_hi = [a.ax_max(u_c), a.delta_max];
        data.speed = xi[U];
        let pad = self.ocp.window_padding;
        let margin = self.ocp.tube_margin;
        let windows = self
            .gates
            .map(|g| ((g.x_lo - pad - xi[X]) / u_c, (g.x_hi + pad - xi[X]) / u_c));
        for (k, band) in data.tube.iter_mut().enumerate() {
            let t = (k + 1) as f64 * self.ocp.dt;
            *band = [-TUBE_OFF, TUBE_OFF];
            for (g, &(t_lo, t_hi)) in self.gates.iter().zip(&windows) {
                if t >= t_lo && t <= t_hi {
                    band[0] = band[0].max(g.y_lo + margin);
                    band[1] = band[1].min(g.y_hi - margin);
                }
            }
        }
    }
}
