"""Converters from Open X-Embodiment (RLDS in TFDS TFRecord form) to LeRobotDataset v3, without TensorFlow.

Import name `lerobot_robodreamer_converters` (the repository folder `dataset_converters/`). One module
per concept, bottom-up:

- `tfrecord`       TFRecord framing with CRC-32C checks, streamed one record at a time
- `example_proto`  the `tf.train.Example` messages, built from a descriptor in Python
- `tfds_metadata`  `dataset_info.json` (shards) and `features.json` (feature spec) of a TFDS directory
- `mapping`        how an RT-1-style dataset's keys map onto LeRobot features (RT-1 registered by name)
- `episode`        one RLDS episode record -> validated, decoded LeRobot frames
- `convert_rt1`    the `robodreamer-convert-rt1` CLI: parallel, resumable, merged with LeRobot's aggregator
- `datatrove_step` the same conversion as a datatrove `PipelineStep` (Slurm / local executors)
"""

from .errors import BadRecordError, ConversionError

__all__ = ["BadRecordError", "ConversionError"]
