"""Hardware I/O through NI's ``nidaqmx`` library (the ``daq`` extra, imported lazily).

:mod:`.nidaqmx_io`: the daq_rig node's AO + AI tasks on one sample clock;
:mod:`.streamer`: the block-streaming protocol of a run; :mod:`.faults`: DAQmx errors as
:class:`~.faults.DaqFault` with a one-line fix; :mod:`.stage`: the xy stage's static AO moves.
"""
