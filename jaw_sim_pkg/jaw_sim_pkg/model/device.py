"""
The unloading device: Fresistance = Foffset + Fmagnet + Fvibration + Fend after release.

While the solenoid holds, the lower bar does not move and Fresistance equals the bite force.
After release (time t_s since release) the components are:
* Foffset: dry friction and imbalance of the lower bar, constant;
* Fmagnet: the decaying remnant field, (Fstart - Foffset) exp(-t/tau) / (1 + x/gap)^2, so
  Fresistance is continuous at the release; the pull of a solenoid on its armature falls
  with the air gap the bar opens (x: bar travel; gap: the equivalent gap of the magnetic
  circuit, 0 = no gap dependence, the earlier law);
* Fvibration: a damped vibration of the bar, A Fstart exp(-t/tau_v) sin(2 pi f t);
* Fend: Hunt-Crossley contact with the rubber-capped end stop at the travel distance.
"""

import math

from ._jit import njit


@njit
def components(t_s, x_m, v_m_s, fstart_n, travel_m, offset_n, magnet_tau_s, magnet_gap_m,
               vib_amplitude, vib_frequency_hz, vib_tau_s, end_stiffness, end_damping, out):
    """Fill ``out`` with (Fresistance, Foffset, Fmagnet, Fvibration, Fend) [N]."""
    if t_s < 0.0:
        t_s = 0.0
    f_offset = offset_n
    f_magnet = (fstart_n - offset_n) * math.exp(-t_s / magnet_tau_s)
    if magnet_gap_m > 0.0 and x_m > 0.0:
        g = 1.0 + x_m / magnet_gap_m
        f_magnet /= g * g
    f_vib = (vib_amplitude * fstart_n * math.exp(-t_s / vib_tau_s)
             * math.sin(2.0 * math.pi * vib_frequency_hz * t_s))
    f_end = 0.0
    pen = x_m - travel_m
    if pen > 0.0:
        f_end = end_stiffness * pen ** 1.5 * (1.0 + 1.5 * end_damping * v_m_s)
        if f_end < 0.0:
            f_end = 0.0
    out[0] = f_offset + f_magnet + f_vib + f_end
    out[1] = f_offset
    out[2] = f_magnet
    out[3] = f_vib
    out[4] = f_end
