"""The API's routers: health, machines, jobs, and the views the web page draws from."""
