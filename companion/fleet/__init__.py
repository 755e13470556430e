"""Fleet scale: batch replay on a Dask cluster (:mod:`.dask_batch`), per-flight health
figures (:mod:`.flight_stats`) and health trends per vehicle and sensor across flights
(:mod:`.trends` → ``OUT/fleet.json``, :mod:`.fleet_html` → ``OUT/fleet.html``)."""
