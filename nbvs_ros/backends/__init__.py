"""What sits between the nodes and the hardware, by what each thing is.

* :mod:`.rig_link`: the z-piezo driver's link to the rig side over DDS (command blocks out,
  photodiode blocks back as acknowledgements, refusals on ``/nbvs/rig/fault``); the rig side
  is the ``sim_plant`` node (simulated) or the ``daq_rig`` node (a DAQ board).
* :mod:`.hardware`: hardware I/O through NI's ``nidaqmx`` library (imported lazily):
  :mod:`.hardware.nidaqmx_io` (the daq_rig's AO + AI tasks), :mod:`.hardware.streamer`
  (its block-streaming protocol), :mod:`.hardware.faults` (DAQmx errors and their fixes),
  :mod:`.hardware.stage` (the xy stage's static AO moves).
* :mod:`.simdaq`: simulated devices: a NI-DAQmx board behind NI's gRPC API (``nbvs sim-daq``).
* :mod:`.errors`: :class:`~.errors.BackendError`, which all of them raise.

Nothing is imported here, so a ROS-free module (hardware, simdaq) never loads rclpy.
"""
