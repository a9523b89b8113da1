"""From records to material parameters: compliance (Eq. 6-9), spectra, the Prony fit (Eq. 10-12),
uncertainty budget, validity checks, the analysis pipeline.

ROS-free; see docs/architecture.md for the layer order inside core."""
