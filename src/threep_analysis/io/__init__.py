"""Readers, writers and validation of the raw-data contract (docs/data-format.md).

Modules: ``errors`` (DataError), ``dlt`` (DLT coefficients, projection, reconstruction),
``dltdv`` (DLTdv xyzpts/xypts/xyzres files), ``forces`` (force-sensor CSVs), ``dataset``
(Dataset, load_dataset, load_track(s)), ``validate`` (validate_dataset, Problem,
format_report; the engine of ``threep validate``).
"""
