"""Fitting σ, κ (and the apparent spring constant) to processed force–indentation curves.

Modules: :mod:`.models` (pure SI model functions, cached interpolated theory),
:mod:`.data` (fit data from processed curves), :mod:`.strategies` (single-curve
and multi-pore fits), :mod:`.selection` (linear vs nonlinear theory),
:mod:`.uncertainty` (profile likelihood, systematic Monte Carlo),
:mod:`.records` (plain result records), :mod:`.bench` (timings).
"""
