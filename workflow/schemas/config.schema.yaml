$schema: "https://json-schema.org/draft/2020-12/schema"
description: configuration of the threep-analysis workflow
type: object
properties:
  dataset:
    type: string
    pattern: "^[A-Za-z0-9_][A-Za-z0-9_.-]*$"
    not: {pattern: "^[.]+$"}
    description: folder name under raw_dir (letters, digits, '_', '-', '.'; not starting with '-' or '.')
  raw_dir:
    type: string
  results_dir:
    type: string
  truth_dir:
    type: string
    default: data/truth
    description: folder of virtual-lab truth files <dataset>.json (read only by the report's headline rule)
  claw_threshold_mm_s:
    type: number
    exclusiveMinimum: 0
    maximum: 10000
    description: claw ground-speed threshold separating stick from slip (paper 35 mm/s)
  locomotion:
    type: object
    default: {dip_min_rel_depth: 0.05}
    properties:
      dip_min_rel_depth:
        type: number
        minimum: 0
        maximum: 1
        default: 0.05
        description: effect size a narrow-band speed dip needs, as a fraction of the line through its neighbours (0 = significance only)
    required: [dip_min_rel_depth]
    additionalProperties: false
  bootstrap:
    type: object
    properties:
      n_resamples:
        type: integer
        minimum: 100
        maximum: 1000000
      seed:
        type: integer
        minimum: 0
        maximum: 4294967295
    required: [n_resamples, seed]
    additionalProperties: false
  viewer:
    type: object
    properties:
      trials:
        oneOf:
          - type: string
            enum: [default, all]
          - type: array
            description: a list of trial ids
            items: {type: string, minLength: 1}
            minItems: 1
    required: [trials]
    additionalProperties: false
  gap_benchmark:
    type: object
    properties:
      n: {type: integer, minimum: 1, maximum: 10000}
      seed: {type: integer, minimum: 0, maximum: 4294967295}
      dir: {type: string, description: "output folder of the benchmark (not empty, not inside raw data)"}
    required: [n, seed, dir]
    additionalProperties: false
required: [gap_benchmark, dataset, raw_dir, results_dir, claw_threshold_mm_s, bootstrap, viewer]
additionalProperties: false
