"""File input for the offline analysis (CSV; bags live in nbvs_ros.bag)."""
