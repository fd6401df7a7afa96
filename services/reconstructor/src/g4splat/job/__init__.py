"""The job core every stage stands on: the context a stage receives (`context`), the stage
interface (`stage`), the runner that owns resume, timing, progress and the manifest (`runner`,
`manifest`), the job folder's layout (`layout`) and what a stage asks of an inpainter
(`inpaint`). Nothing here imports a stage, the config tree or an adapter."""
