# One run per results folder, and no temporaries left by an interrupted one.
# Snakemake's own lock covers only its --directory: a second run with another working
# directory but the same results folder would delete and rewrite this run's outputs. The
# lock (threep_analysis.runlock, fcntl.flock on results/<dataset>/.threep-run.lock) is taken
# here, after the DAG is built and before any job starts (dry runs never take it), held by
# this Snakemake process for the whole run and dropped by the kernel when the process ends,
# also after kill -9. Holding it, the run removes the hidden temporaries of the atomic
# writer (.<name>.<random>.tmp.<ext>) that a killed run left under results/<dataset>/.

_RUN_LOCK = []


onstart:
    from threep_analysis.atomic import clean_temporaries
    from threep_analysis.runlock import ResultsBusy, acquire

    try:
        _RUN_LOCK.append(acquire(RES, workdir=Path.cwd()))
        removed = clean_temporaries(RES)
    except ResultsBusy as exc:
        raise WorkflowError(str(exc)) from None
    except OSError as exc:  # the folder cannot be made, or a temporary cannot be removed
        raise WorkflowError(f"results folder {RES}: {exc.strerror or exc}: "
                            f"{exc.filename}; results_dir must be a folder you can write to") from None
    for p in removed:
        print(f"removed {p}: temporary file of an interrupted run", file=sys.stderr)


onsuccess:
    for lock in _RUN_LOCK:
        lock.release()


onerror:
    for lock in _RUN_LOCK:
        lock.release()
