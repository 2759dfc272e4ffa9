"""The files a person writes: mission files and sweep files, the checked TOML reading they
share, and the bounds and units of every number they take."""
