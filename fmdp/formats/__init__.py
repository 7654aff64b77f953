"""The file formats: declarative TOML domains (templates, mechanisms, the loader), SPUDD both ways,
and the catalog of registered domain names."""
