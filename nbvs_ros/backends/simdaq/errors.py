"""DAQmx errors of the simulated device and how they travel over gRPC.

Each error is named by its :class:`nidaqmx.error_codes.DAQmxErrors` member and takes its
code from that enum (the library the server's stubs come from), so no number is written
here; ``tests/backends/test_simdaq_units.py`` checks that every name the device raises has
a message and is the library's.  Messages follow the NI wording: the description, then
``Channel Name:``/``Task Name:`` lines.

On the wire (what the NI gRPC Device Server does, ``ApiErrorAndDescriptionToStatus`` in
ni/grpc-device): status UNKNOWN, details = the message, trailing metadata
``ni-error=<code>`` and, for reads/writes, ``ni-samps-per-chan-read``/``-written``; the
library turns that into ``DaqError``/``DaqReadError``/``DaqWriteError`` with the code.
"""

from __future__ import annotations

from nidaqmx.error_codes import DAQmxErrors

#: NI's description of each DAQmxErrors member the device raises (GetErrorString).
_TEXT: dict[str, str] = {
    "INVALID_ATTRIBUTE_VALUE": "Requested value is not a supported value for this property. "
    "The property value may be invalid because it conflicts with another property.",
    "INVALID_TASK": "Task specified is invalid or does not exist.",
    "DUPLICATE_TASK": "Task name specified conflicts with an existing task name.",
    "PHYSICAL_CHAN_DOES_NOT_EXIST": "Physical channel specified does not exist on this device.",
    "INVALID_DEVICE_ID": "Device identifier is invalid.",
    "READ_BUFFER_TOO_SMALL": "Buffer is too small to fit read data.",
    "SAMPLES_WILL_NEVER_BE_AVAILABLE": "Attempted to read samples beyond the final sample "
    "acquired. The acquisition has stopped, therefore the samples specified by the "
    "combination of position and offset will never be available.",
    "SAMPLES_NO_LONGER_AVAILABLE": "The application is not able to keep up with the hardware "
    "acquisition. Attempted to read samples that are no longer available. Increasing the "
    "buffer size, reading the data more frequently, or specifying a fixed number of samples "
    "to read instead of reading all available samples might correct the problem.",
    "SAMPLES_NOT_YET_AVAILABLE": "Some or all of the samples requested have not yet been "
    "acquired. To wait for the samples to become available use a longer read timeout or "
    "read later in your program.",
    "GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES": "The generation has stopped to prevent "
    "the regeneration of old samples. Your application was unable to write samples to the "
    "background buffer fast enough to prevent old samples from being regenerated.",
    "SAMPLES_CAN_NOT_YET_BE_WRITTEN": "Some or all of the samples to write could not be "
    "written to the buffer yet. More space will free up as samples currently in the buffer "
    "are generated.",
    "ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT": "Specified property is not supported by the "
    "device or is not applicable to the task.",
    "WRITE_NO_OUTPUT_CHANS_IN_TASK": "Write cannot be performed, because there are no output "
    "channels in this task.",
    "READ_NO_INPUT_CHANS_IN_TASK": "Read cannot be performed, because there are no input "
    "channels in this task.",
    "OUTPUT_BUFFER_EMPTY": "Generation cannot be started because the output buffer is empty. "
    "Write data before starting a buffered generation.",
    "CHAN_NOT_IN_TASK": "Specified channel is not in the task.",
    "CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING": "Specified operation cannot be performed while "
    "the task is running.",
    "CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK": "Specified operation cannot be performed "
    "when there are no channels in the task.",
    "MULTI_CHAN_TYPES_IN_TASK": "Task cannot contain a channel of the specified type because "
    "it already contains channels of a different type.",
    "WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE": "Wait Until Done did not indicate that the task "
    "was done within the specified timeout.",
    "INVALID_AO_DATA_WRITE": "Attempted writing analog data that is too large or too small. "
    "Change Minimum Value and Maximum Value to reflect the range of the channel.",
    "RESOURCE_ALREADY_RESERVED": "The specified resource is reserved. The operation could not "
    "be completed as specified.",
    "INVALID_ROUTING_SOURCE_TERMINAL_NAME_ROUTING": "Source terminal to be routed could not "
    "be found on the device.",
}

#: DAQmxErrors member name -> code (the subset the device raises), from the library.
CODES: dict[str, int] = {name: DAQmxErrors[name].value for name in _TEXT}


class DaqmxError(Exception):
    """A DAQmx error raised by the device: ``code`` (< 0), NI's message, and extra lines.

    ``samps_read``/``samps_written`` (per channel) make the library raise
    ``DaqReadError``/``DaqWriteError``; None leaves them out of the trailing metadata.
    """

    def __init__(
        self,
        name: str,
        *details: str,
        samps_read: int | None = None,
        samps_written: int | None = None,
    ) -> None:
        self.name = name
        self.code = CODES[name]
        self.samps_read = samps_read
        self.samps_written = samps_written
        super().__init__("\n".join((_TEXT[name], *[d for d in details if d])))

    def trailing_metadata(self) -> tuple[tuple[str, str], ...]:
        md = [("ni-error", str(self.code))]
        if self.samps_read is not None:
            md.append(("ni-samps-per-chan-read", str(self.samps_read)))
        if self.samps_written is not None:
            md.append(("ni-samps-per-chan-written", str(self.samps_written)))
        return tuple(md)


def error_string(code: int) -> str:
    """NI's description of ``code`` (GetErrorString), '' for codes the device never raises."""
    for name, value in CODES.items():
        if value == code:
            return _TEXT[name]
    return ""
