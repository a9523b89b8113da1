"""Report figures (paper Fig. 4-11, Table I as a plot, multi-session comparisons).

Every function returns a :class:`matplotlib.figure.Figure` with an Agg canvas attached; no
pyplot, so no global figure state.  Inputs are :class:`~nbvs_ros.session_data.SessionData`
(SI arrays); axes are labelled in SI units with an engineering prefix chosen from the data.

Figures only draw: the numbers they show (Welch PSDs, the H1 frequency response and its -3 dB
crossing, amplitude spectra, the creep standard-error band) come from the ROS-free
:mod:`nbvs_ros.core.identification.spectra` and :mod:`nbvs_ros.core.model.prony`, session-level
selections from
:mod:`nbvs_ros.report.data` -- the same functions that fill ``results.json``.

Long time series are drawn with min/max decimation (:func:`envelope_indices`): every plotted
bin keeps its extreme samples, so the drawn envelope is exactly that of the data; zoom windows
are drawn at the full sample rate.  Nothing is smoothed.  Spectra use the compliance
convention of :mod:`nbvs_ros.core.identification.compliance` (numpy e^{-jwt}): storage compliance
J'(w) = Re[jw J(jw)], loss compliance J''(w) = -Im[jw J(jw)].
"""

from .calibration import fig_calibration_force_curve, fig_calibration_thermal
from .compare import fig_compare_compliance, fig_compare_creep
from .material import fig_compliance, fig_creep, fig_prony_fit, fig_rheology
from .style import envelope_indices, inverse_prefix, new_figure, si_prefix, styled, zoom_window
from .tracking import (
    fig_deflections,
    fig_force_spectra,
    fig_frequency_response,
    fig_input_output_spectra,
    fig_iteration_errors,
    fig_tracking,
)

__all__ = [
    "envelope_indices",
    "fig_calibration_force_curve",
    "fig_calibration_thermal",
    "fig_compare_compliance",
    "fig_compare_creep",
    "fig_compliance",
    "fig_creep",
    "fig_deflections",
    "fig_force_spectra",
    "fig_frequency_response",
    "fig_input_output_spectra",
    "fig_iteration_errors",
    "fig_prony_fit",
    "fig_rheology",
    "fig_tracking",
    "inverse_prefix",
    "new_figure",
    "si_prefix",
    "styled",
    "zoom_window",
]
