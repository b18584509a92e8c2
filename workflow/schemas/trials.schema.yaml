$schema: "https://json-schema.org/draft/2020-12/schema"
description: one row of trials.csv (all cells arrive as strings; numeric ranges are checked by `threep validate`)
type: object
properties:
  trial:
    type: string
    pattern: "^[A-Za-z0-9_.-]+$"
  experiment:
    type: string
    enum: [locomotion, claw_drag, claw_self_pull, stopping, transmission_bench, transmission_sweep]
  setup:
    type: string
    enum: [tunnel, free, bench, stage]
  frequency_hz:
    type: string
    pattern: "^$|^[-+]?([0-9]+\\.?[0-9]*|\\.[0-9]+)([eE][-+]?[0-9]+)?$"
  amplitude:
    type: string
    pattern: "^$|^[-+]?([0-9]+\\.?[0-9]*|\\.[0-9]+)([eE][-+]?[0-9]+)?$"
  rate_hz:
    type: string
    pattern: "^[-+]?([0-9]+\\.?[0-9]*|\\.[0-9]+)([eE][-+]?[0-9]+)?$"
  file:
    type: string
    minLength: 1
  calibration:
    type: string
  notes:
    type: string
required: [trial, experiment, setup, frequency_hz, amplitude, rate_hz, file]
# extra columns (operator, date, surface, ...) are text; `threep validate` refuses a name
# close to a known column (io.validate.extra_columns)
additionalProperties:
  type: string
